"""Safe control on the field: an MPC whose safety constraint is the field's linearised barrier (docs/control.md)."""

from .config import MPCConfig as MPCConfig
from .mpc import MPCInfo as MPCInfo
from .mpc import SafeMPC as SafeMPC

__all__ = ["MPCConfig", "MPCInfo", "SafeMPC"]
