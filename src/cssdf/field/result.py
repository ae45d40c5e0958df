"""What a query returns: small typed results a controller can unpack (``d, g, i = field.query(q, p)``)."""

from __future__ import annotations

from typing import Any, NamedTuple

from .rules.composite import FAR as FAR
from .rules.composite import SELF as SELF


class FieldQuery(NamedTuple):
    """``distance (B,)`` in radians (eq. 4), ``gradient (B, dof)`` in joint units (None with
    ``grad=False``), ``index (B,)`` of the deciding point (``SELF`` = -1: self-collision or a joint limit
    decides; ``FAR`` = -2: beyond a query's ``max_distance``). Unbatched ``q (dof,)`` gives unbatched
    fields; numpy in gives numpy out."""

    distance: Any
    gradient: Any
    index: Any


class QueryStats(NamedTuple):
    """What a query spent and set aside (``DistanceField.query_with_stats``): ``evaluated`` network rows
    (the culling's effect), ``set_aside`` points held by the links no joint moves and not counted as
    collisions (the robot's mount, ``DistanceField.fixed_links``; summed over the point sets of a
    ``(B, N, dim)`` query; 0 with ``fixed_links=True``)."""

    evaluated: int
    set_aside: int


class Candidates(NamedTuple):
    """The points a truncated query can need (``DistanceField.candidates``): ``points (B, M, dim)`` per
    configuration, padded with ``sentinel (dim,)`` (a point no sphere can reach: its value is the self
    term's, so it never decides a query of the points alone), and ``index (B, M)`` into the cloud (-1: a
    sentinel). A query over ``points`` at the same or a smaller truncation answers as over the cloud."""

    points: Any
    index: Any
    sentinel: Any


class Minima(NamedTuple):
    """A cloud's separated minima (``DistanceField.minima``): ``distance (B, count)`` (rad), ``gradient (B,
    count, dof)`` (None with ``grad=False``) and ``index (B, count)`` into the cloud; ``FAR`` where no
    point is left within the truncation (the distance is then ``max_distance``, the gradient 0)."""

    distance: Any
    gradient: Any
    index: Any
