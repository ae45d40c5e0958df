"""Query engine over a trained field."""

from .distance_field import DistanceField as DistanceField
from .pretrained import load_field as load_field
from .pretrained import pretrained_names as pretrained_names

__all__ = ["DistanceField", "load_field", "pretrained_names"]
