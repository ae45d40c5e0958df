"""The build pipeline's last stages: from a trained model to a field users load. ``ship`` measures a
model on held-out data, chooses its query settings (the first-order blend and the escape) on
validation data, and writes the field folder (``cssdf/field/pretrained/<name>/`` for the shipped ones)."""
