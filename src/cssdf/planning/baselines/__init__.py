"""The paper's optimisation baselines, written from their papers on the robot's sphere model and a
Euclidean distance grid (geometry/distance_grid.py): CHOMP (``chomp``) and STOMP (``stomp``). They are
peers for the planning experiment, not planners of ours: nothing verifies their output, the experiment
judges it with the exact checker (docs/planning.md "Optimisation baselines")."""

from .chomp import CHOMPOptions as CHOMPOptions
from .chomp import chomp as chomp
from .costs import CostWeights as CostWeights
from .stomp import STOMPOptions as STOMPOptions
from .stomp import stomp as stomp
from .trajectory import BaselineResult as BaselineResult

__all__ = ["BaselineResult", "CHOMPOptions", "CostWeights", "STOMPOptions", "chomp", "stomp"]
