"""Exact ground truth: the C-space distance oracle and its kinematic bounds."""

from .oracle import Oracle as Oracle, OracleConfig as OracleConfig
from .oracle import cspace_distance as cspace_distance, self_distance as self_distance
