"""The two query engines: ``torch_engine`` (any device, the reference) and ``compiled`` + ``kernel`` (numba, CPU)."""
