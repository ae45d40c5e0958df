"""Shards as Ray tasks (``cssdf generate --ray auto|ADDRESS``; the optional extra ``cssdf[ray]``).

Labelling outgrows one machine long before training does, and shards are independent by design (each
draws from its own seed ``(seed, index)``), so each shard is one Ray task. Tasks return the arrays;
each task labels its shard as the driver's own process would (data/shards.py); the driver
(data/generate.py) writes every shard and the manifest atomically, in the order the tasks
finish, so workers need no shared file system and a killed driver resumes at the missing shards.
A task that raises or whose worker dies is retried (``RETRIES``); one that still fails stops the run
with a typed error, the shards already written kept.

Workers rebuild the robot, the spatial hash and the oracle once per process (cached): a registered
robot by name, any other from its URDF path (which must exist on every node: example-robot-data
paths are stored relative to its install, docs/data.md) and the sphere file's text, sent with the task.
Each task labels on one thread (``num_cpus=1``): Ray's parallelism is across shards.
"""

from __future__ import annotations

import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import CssdfError, InvalidInputError, MissingDependencyError
from ..robots.bundle import portable_path, resolved_path
from ..robots.registry import load_robot, robot_names
from ..robots.robot import check_robot
from ..robots.urdf import robot_from_urdf
from .shards import generate_shard, shard_tools

RETRIES = 3
CONNECT_TIMEOUT_S = 5.0


class RayClusterError(CssdfError, ConnectionError):
    """A Ray cluster address that cannot be reached, or a shard task that failed after its retries."""


def _ray():
    try:
        import ray
    except ImportError as exc:
        raise MissingDependencyError("generation on Ray needs the extra: pip install 'cssdf[ray]'") from exc
    return ray


def check_address(address: str) -> None:
    """Fail in seconds on an unreachable head (ray.init would retry for minutes): a TCP connect to
    ``host:port`` (``ray://`` client addresses included; the port defaults to Ray's 6379)."""
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host:
        host, port = hostport, "6379"
    try:
        port_n = int(port)
    except ValueError:
        raise InvalidInputError(f"Ray address '{address}' is not HOST:PORT") from None
    try:
        socket.create_connection((host, port_n), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise RayClusterError(
            f"Ray cluster at '{address}' cannot be reached ({exc}): start it with `ray start --head` "
            "(docs/data.md, 'Generation on a Ray cluster'), or use --ray auto"
        ) from exc


def robot_spec(robot) -> dict:
    """What a worker needs to rebuild ``robot`` exactly (checked against its sphere file's sha256)."""
    desc = robot.description
    spec = {"name": robot.name, "spheres_sha256": desc.spheres_sha256}
    if robot.name in robot_names() or desc.urdf is None:
        return spec | {"registered": True}
    return spec | {
        "registered": False,
        "urdf": portable_path(desc.urdf),
        "srdf": portable_path(desc.srdf),
        "locked": dict(desc.locked_joints),
        "spheres_yaml": Path(desc.spheres).read_text(),
    }


_CACHE: dict = {}


def _worker_tools(spec: dict, cfg):
    key = (spec["name"], spec["spheres_sha256"], cfg)
    if key not in _CACHE:
        if spec["registered"]:
            robot = load_robot(spec["name"])
        else:
            path = Path(tempfile.gettempdir()) / f"cssdf_spheres_{spec['spheres_sha256'][:16]}.yaml"
            path.write_text(spec["spheres_yaml"])
            robot = robot_from_urdf(
                resolved_path(spec["urdf"]),
                srdf=resolved_path(spec["srdf"]),
                spheres=path,
                name=spec["name"],
                locked=spec["locked"] or None,
            )
        check_robot({"robot": spec["name"], "spheres_sha256": spec["spheres_sha256"]}, robot, "Ray worker's robot")
        _CACHE.clear()  # one dataset at a time per worker
        _CACHE[key] = (robot, *shard_tools(robot, cfg))
    return _CACHE[key]


FAIL_ONCE_ENV = "CSSDF_RAY_FAIL_ONCE"  # fault injection for the retry test: a folder of markers


def _fail_once(index: int) -> None:
    """With ``CSSDF_RAY_FAIL_ONCE=DIR`` set, each shard's first attempt raises (its marker in DIR
    says it has failed once): how tests show that a failed task is retried."""
    import os

    folder = os.environ.get(FAIL_ONCE_ENV)
    if folder:
        marker = Path(folder) / f"shard_{index}"
        if not marker.exists():
            marker.touch()
            raise RuntimeError(f"injected failure of shard {index} ({FAIL_ONCE_ENV})")


def _label_shard(spec: dict, cfg, index: int, n: int) -> dict[str, np.ndarray]:
    import numba

    _fail_once(index)
    numba.set_num_threads(1)
    robot, oracle, spatial_hash = _worker_tools(spec, cfg)
    return generate_shard(robot, oracle, n, cfg, index, spatial_hash)


def ray_shard_results(
    robot, cfg, todo: list[tuple[int, int]], address: str, workers: int = 0
) -> Iterator[tuple[int, int, dict]]:
    """``(index, requested, shard)`` for every ``(index, requested)`` of ``todo``, as tasks finish.
    ``address``: ``"auto"`` starts a local instance (``workers`` CPUs, default all) and stops it after;
    anything else joins that cluster."""
    if not todo:
        return
    ray = _ray()
    started = not ray.is_initialized()
    if started:
        if address == "auto":
            ray.init(num_cpus=workers or None, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            check_address(address)
            ray.init(address=address, log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=True)(_label_shard)
        spec = ray.put(robot_spec(robot))
        in_flight = {}
        limit = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
        pending = list(todo)
        while pending or in_flight:
            while pending and len(in_flight) < limit:
                i, n = pending.pop(0)
                in_flight[task.remote(spec, cfg, i, n)] = (i, n)
            done, _ = ray.wait(list(in_flight), num_returns=1)
            i, n = in_flight.pop(done[0])
            try:
                shard = ray.get(done[0])
            except Exception as exc:  # a Ray task error wraps the worker's exception
                raise RayClusterError(f"shard {i} failed after {RETRIES} retries: {exc}") from exc
            yield i, n, shard
    finally:
        if started:
            ray.shutdown()


__all__ = ["RayClusterError", "check_address", "ray_shard_results", "robot_spec"]
