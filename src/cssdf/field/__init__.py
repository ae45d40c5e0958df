"""The query engine over a trained field: the public surface of ``cssdf.field``.

Layout (docs/architecture.md): ``distance_field`` (the API), ``result`` (typed results), ``rules/``
(each certified rule with its torch and numba forms side by side), ``network`` (the inference network,
both forms), ``engines/`` (the torch engine and the compiled CPU kernel), ``pretrained`` / ``export``.
"""

from .distance_field import DistanceField as DistanceField
from .pretrained import load_field as load_field
from .pretrained import pretrained_names as pretrained_names
from .result import FAR as FAR
from .result import SELF as SELF
from .result import Candidates as Candidates
from .result import FieldQuery as FieldQuery
from .result import Minima as Minima
from .result import QueryStats as QueryStats
from .rules.escape import Escape as Escape
from .rules.first_order import Blend as Blend

__all__ = [
    "FAR",
    "SELF",
    "Blend",
    "Candidates",
    "DistanceField",
    "Escape",
    "FieldQuery",
    "Minima",
    "QueryStats",
    "load_field",
    "pretrained_names",
]
