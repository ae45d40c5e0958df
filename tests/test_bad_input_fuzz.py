"""Bad input at every public entry point: a typed ``cssdf.errors`` exception whose message names the
argument, or the documented result. One table, walked in a few seconds; the regressions of the bad-input
issue (wrong answers, raw tracebacks, unclear errors) are rows of it or tests below it.

Verdicts: ``typed`` (the expected error class, its message naming the argument), ``documented`` (an
accepted input whose result is checked against what the docstring says). The test prints the counts.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pytest
import torch

import cssdf
from cssdf import errors
from cssdf.build.config import BuildConfig
from cssdf.build.pipeline import build
from cssdf.cli import main as cli_main
from cssdf.data.dataset import ShardDataset
from cssdf.field.pretrained import load_field

BIG = 1e300  # finite in float64, inf in float32


@dataclass(frozen=True)
class Case:
    """One bad input: ``call()`` must raise ``error`` with ``names`` in its message, or (``error`` None)
    return a value ``check`` accepts."""

    entry: str
    what: str
    call: Callable[[], Any]
    error: type | None = None
    names: str = ""
    check: Callable[[Any], bool] | None = None


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bad_input")
    a_file = tmp / "a_file"
    a_file.write_text("not a folder")
    (tmp / "corrupt.yaml").write_text("a: [1, 2\n b")
    (tmp / "list.yaml").write_text("- 1\n- 2\n")
    (tmp / "bad_model").mkdir()
    (tmp / "bad_model" / "model.json").write_text(json.dumps({"format": "cssdf-net/1"}))
    (tmp / "not_json").mkdir()
    (tmp / "not_json" / "model.json").write_text("{ nope")
    for name, doc in (("no_robot", {"bad": 1}), ("no_shards", {"robot": "planar2"})):
        (tmp / name).mkdir()
        (tmp / name / "manifest.json").write_text(json.dumps(doc))
    (tmp / "cloud_3d.npy").parent.mkdir(exist_ok=True)
    np.save(tmp / "cloud_3d.npy", np.zeros((4, 3), np.float32))
    return tmp


@pytest.fixture(scope="module")
def planar_field():
    return cssdf.load_field("planar2")


def _cli(*argv: str) -> tuple[int, str]:
    """Runs the CLI in-process: (exit code, stderr's text)."""
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli_main(list(argv))
        except SystemExit as exc:  # argparse's own usage errors
            code = int(exc.code or 0)
    return code, err.getvalue()


def _cases(f, env) -> list[Case]:
    q0, goal = np.zeros(2), np.array([1.0, 0.0])
    pts = np.array([[-3.0, -3.0], [-3.0, -2.5]], np.float32)  # behind the arm: every plan below is solvable
    wall = np.c_[np.linspace(1.5, 5.5, 30) * np.cos(0.6), np.linspace(1.5, 5.5, 30) * np.sin(0.6)]
    E = errors
    cases: list[Case] = []
    add = cases.append

    # ---- field.query / pointwise / minima / candidates: shapes, dtypes, devices, values, options
    bad_q = [
        ("q 3-D", np.zeros((1, 1, 2)), E.ShapeError, "q"),
        ("q wrong dof", np.zeros(3), E.DofMismatchError, "q"),
        ("q empty dof", np.zeros((2, 0)), E.DofMismatchError, "q"),
        ("q NaN", np.array([np.nan, 0.0]), E.NonFiniteInputError, "q"),
        ("q inf", np.array([np.inf, 0.0]), E.NonFiniteInputError, "q"),
        ("q overflows float32", np.full(2, BIG), E.NonFiniteInputError, "q"),
        ("q bool", np.array([True, False]), E.InvalidInputError, "q"),
        ("q complex", np.array([1j, 0]), E.InvalidInputError, "q"),
        ("q object", np.array([object(), 1], dtype=object), E.InvalidInputError, "q"),
        ("q str", "0 0", E.InvalidInputError, "q"),
        ("q str array", np.array(["a", "b"]), E.InvalidInputError, "q"),
        ("q ragged list", [[0.0, 1.0], [0.0]], E.InvalidInputError, "q"),
        ("q torch bool", torch.tensor([True, False]), E.InvalidInputError, "q"),
        ("q torch complex", torch.tensor([1j, 0j]), E.InvalidInputError, "q"),
        ("q meta device", torch.zeros(2, device="meta"), E.InvalidInputError, "q"),
        ("q None", None, E.InvalidInputError, "q"),
    ]
    for what, q, err, name in bad_q:
        add(Case("field.query", what, lambda q=q: f.query(q, pts), err, name))
        add(Case("field.pointwise", what, lambda q=q: f.pointwise(q, pts), err, name))
    bad_p = [
        ("points 1-D", np.zeros(2), E.ShapeError, "points"),
        ("points 4-D", np.zeros((1, 1, 1, 2)), E.ShapeError, "points"),
        ("points 3-D for 2-D robot", np.zeros((4, 3)), E.PointDimensionError, "points"),
        ("points NaN", np.array([[np.nan, 0.0]]), E.NonFiniteInputError, "points"),
        ("points overflow float32", np.full((2, 2), BIG), E.NonFiniteInputError, "points"),
        ("points complex", np.zeros((2, 2), complex), E.InvalidInputError, "points"),
        ("points str", "cloud", E.InvalidInputError, "points"),
        ("points meta", torch.zeros(2, 2, device="meta"), E.InvalidInputError, "points"),
        ("points per-config count", np.zeros((3, 4, 2)), E.ShapeError, "points"),
    ]
    for what, p, err, name in bad_p:
        add(Case("field.query", what, lambda p=p: f.query(q0, p), err, name))
        add(Case("field.pointwise", what, lambda p=p: f.pointwise(q0, p), err, name))
    ref = f.query(q0, pts)
    for what, q in (
        ("q float16", np.zeros(2, np.float16)),
        ("q bfloat16", torch.zeros(2, dtype=torch.bfloat16)),
        ("q int", np.zeros(2, np.int64)),
        ("q list", [0, 0]),
        ("points require grad", None),
    ):
        pp = torch.tensor(pts, requires_grad=True) if q is None else pts
        qq = q0 if q is None else q
        add(
            Case(
                "field.query",
                f"{what}: read as float32 (module _arrays)",
                lambda qq=qq, pp=pp: f.query(qq, pp),
                check=lambda r: np.isclose(float(np.asarray(r.distance, np.float32)), float(ref.distance), atol=1e-6),
            )
        )
    add(
        Case(
            "field.query",
            "points empty: the self term",
            lambda: f.query(q0, np.zeros((0, 2))),
            check=lambda r: int(r.index) == -1 and r.distance == f.query(q0).distance,
        )
    )
    add(
        Case(
            "field.query",
            "q empty batch",
            lambda: f.query(np.zeros((0, 2)), pts),
            check=lambda r: r.distance.shape == (0,),
        )
    )
    for what, kw, name in (
        ("grad='no'", {"grad": "no"}, "grad"),
        ("cull=1", {"cull": 1}, "cull"),
        ("self_term=None", {"self_term": None}, "self_term"),
        ("max_distance 0", {"max_distance": 0.0}, "max_distance"),
        ("max_distance -1", {"max_distance": -1.0}, "max_distance"),
        ("max_distance NaN", {"max_distance": float("nan")}, "max_distance"),
        ("max_distance str", {"max_distance": "far"}, "max_distance"),
        ("max_distance True", {"max_distance": True}, "max_distance"),
    ):
        add(Case("field.query", what, lambda kw=kw: f.query(q0, pts, **kw), E.InvalidInputError, name))
    add(Case("field.pointwise", "points None", lambda: f.pointwise(q0, None), E.InvalidInputError, "points"))
    add(
        Case(
            "field.minima",
            "max_distance None",
            lambda: f.minima(q0[None], pts, np.zeros((1, 2)), 0.1, 2, None),
            E.InvalidInputError,
            "max_distance",
        )
    )
    add(
        Case(
            "field.minima",
            "two clouds for one configuration",
            lambda: f.minima(q0[None], np.zeros((2, 2, 2)), np.zeros((1, 2)), 0.1, 2, 0.3),
            E.ShapeError,
            "points",
        )
    )
    add(
        Case(
            "field.minima",
            "count 0: no minima",
            lambda: f.minima(q0[None], pts, np.zeros((1, 2)), 0.1, 0, 0.3),
            check=lambda m: m.distance.shape == (1, 0),
        )
    )
    add(
        Case(
            "field.minima",
            "count -1",
            lambda: f.minima(q0[None], pts, np.zeros((1, 2)), 0.1, -1, 0.3),
            E.InvalidInputError,
            "count",
        )
    )
    add(
        Case(
            "field.minima",
            "separation -1",
            lambda: f.minima(q0[None], pts, np.zeros((1, 2)), -1.0, 2, 0.3),
            E.InvalidInputError,
            "separation",
        )
    )
    add(
        Case(
            "field.minima",
            "away NaN",
            lambda: f.minima(q0[None], pts, np.full((1, 2), np.nan), 0.1, 2, 0.3),
            E.NonFiniteInputError,
            "away",
        )
    )
    add(
        Case(
            "field.query",
            "q list mixing dtypes",
            lambda: f.query([np.zeros(2, np.float32), np.zeros(2)], pts),
            E.InvalidInputError,
            "q",
        )
    )
    add(
        Case(
            "field.candidates",
            "max_distance None",
            lambda: f.candidates(q0[None], pts, None),
            E.InvalidInputError,
            "max_distance",
        )
    )
    add(Case("field.to", "meta device", lambda: f.to("meta"), E.InvalidInputError, "meta"))
    add(Case("field.to", "not a device", lambda: f.to("gpu0"), E.InvalidInputError, "device"))
    add(Case("field.engine", "unknown engine", lambda: setattr(f, "engine", "fast"), E.InvalidInputError, "engine"))
    add(Case("field.margin", "negative margin", lambda: setattr(f, "margin", -0.1), E.InvalidInputError, "margin"))
    add(Case("field.margin", "NaN margin", lambda: setattr(f, "margin", float("nan")), E.InvalidInputError, "margin"))

    # ---- robots
    robot = f.robot
    add(
        Case("robot.sample_configurations", "n = -1", lambda: robot.sample_configurations(-1), E.InvalidInputError, "n")
    )
    add(
        Case(
            "robot.sample_configurations", "n = 2.5", lambda: robot.sample_configurations(2.5), E.InvalidInputError, "n"
        )
    )
    add(
        Case(
            "robot.sample_configurations",
            "n = 0: empty",
            lambda: robot.sample_configurations(0),
            check=lambda r: tuple(r.shape) == (0, 2),
        )
    )
    add(
        Case(
            "robot.sample_configurations",
            "generator int",
            lambda: robot.sample_configurations(3, 7),
            E.InvalidInputError,
            "generator",
        )
    )
    add(Case("robot.spheres", "q NaN", lambda: robot.spheres(np.array([np.nan, 0.0])), E.NonFiniteInputError, "q"))
    add(Case("load_robot", "unknown name", lambda: cssdf.load_robot("pandaa"), E.UnknownRobotError, "pandaa"))
    add(Case("load_robot", "None", lambda: cssdf.load_robot(None), E.InvalidInputError, "robot"))
    add(Case("load_field", "None", lambda: load_field(None), E.InvalidInputError, "load_field"))
    add(Case("Scene.benchmark", "None", lambda: cssdf.Scene.benchmark(None), E.CssdfError, "None"))
    add(Case("load_robot", "missing URDF", lambda: cssdf.load_robot(str(env / "none.urdf")), E.CssdfError, "none.urdf"))

    # ---- ExactChecker
    add(Case("ExactChecker", "a robot's name", lambda: cssdf.ExactChecker("panda"), E.InvalidInputError, "load_robot"))
    add(
        Case(
            "ExactChecker",
            "fixed_links 1",
            lambda: cssdf.ExactChecker(robot, fixed_links=1),
            E.InvalidInputError,
            "fixed_links",
        )
    )
    chk = cssdf.ExactChecker(robot)
    add(
        Case(
            "ExactChecker.points_collision",
            "points 3-D",
            lambda: chk.points_collision(q0, np.zeros((2, 3))),
            E.PointDimensionError,
            "points",
        )
    )
    add(
        Case(
            "ExactChecker.points_collision",
            "q overflow",
            lambda: chk.points_collision(np.full(2, BIG), pts),
            E.NonFiniteInputError,
            "q",
        )
    )

    # ---- plan
    def _warns_and_returns(f):
        with pytest.warns(E.InputWarning, match="dropped"):
            return f()

    def plan(**kw):
        args = {"start": q0, "goal": goal, "points": pts, "method": "sampling", "seed": 0} | kw
        return cssdf.plan(f, args.pop("start"), args.pop("goal"), args.pop("points"), **args)

    for what, kw, err, name in (
        ("method None", {"method": None}, E.InvalidInputError, "method"),
        ("method unknown", {"method": "rrt"}, E.InvalidInputError, "method"),
        ("method ompl unknown", {"method": "ompl:Nope"}, E.InvalidInputError, "method"),
        ("seed -1", {"seed": -1}, E.InvalidInputError, "seed"),
        ("seed 2**70", {"seed": 2**70}, E.InvalidInputError, "seed"),
        ("seed 1.5", {"seed": 1.5}, E.InvalidInputError, "seed"),
        ("seed True", {"seed": True}, E.InvalidInputError, "seed"),
        ("config dict, safe-opt", {"method": "safe-opt", "config": {"safety": 1}}, E.InvalidInputError, "config"),
        ("config dict, sampling", {"config": {"safety": 1}}, E.InvalidInputError, "config"),
        ("scene a dict", {"scene": {"box": 1}}, E.InvalidInputError, "scene"),
        ("margin -1", {"margin": -1.0}, E.InvalidInputError, "margin"),
        ("margin NaN", {"margin": float("nan")}, E.InvalidInputError, "margin"),
        ("time_limit 0", {"time_limit": 0}, E.InvalidInputError, "time_limit"),
        ("time_limit -1", {"time_limit": -1.0}, E.InvalidInputError, "time_limit"),
        ("start wrong dof", {"start": np.zeros(3)}, E.DofMismatchError, "start"),
        ("goal NaN", {"goal": np.array([np.nan, 0])}, E.NonFiniteInputError, "goal"),
        ("goal overflow", {"goal": np.array([BIG, 0])}, E.NonFiniteInputError, "goal"),
        ("goal str", {"goal": "home"}, E.InvalidInputError, "goal"),
        ("start complex", {"start": np.array([1j, 0])}, E.InvalidInputError, "start"),
        ("points overflow", {"points": np.full((3, 2), BIG)}, E.NonFiniteInputError, "points"),
        ("points 3-D", {"points": np.zeros((3, 3))}, E.PointDimensionError, "points"),
        ("points meta", {"points": torch.zeros(3, 2, device="meta")}, E.InvalidInputError, "points"),
    ):
        add(Case("plan", what, lambda kw=kw: plan(**kw), err, name))
    add(
        Case(
            "plan",
            "points require grad: read as data",
            lambda: plan(points=torch.tensor(pts, requires_grad=True)),
            check=lambda r: r.success,
        )
    )
    add(Case("plan", "goal outside the limits", lambda: plan(goal=np.array([10.0, 0.0])), E.EndpointError, "goal"))
    add(Case("plan", "rrt options a dict", lambda: plan(rrt={"range": 1.0}), E.InvalidInputError, "rrt"))
    add(
        Case(
            "plan",
            "points with NaN rows: dropped with a warning, the rest planned around",
            lambda: _warns_and_returns(lambda: plan(points=np.concatenate([pts, [[np.nan, 0.0]]]))),
            check=lambda r: r.success,
        )
    )
    add(
        Case(
            "plan",
            "OptimizerConfig corrupt YAML",
            lambda: cssdf.OptimizerConfig.from_yaml(env / "corrupt.yaml"),
            E.FileFormatError,
            "optimizer config",
        )
    )
    add(
        Case(
            "plan",
            "OptimizerConfig a list",
            lambda: cssdf.OptimizerConfig.from_yaml(env / "list.yaml"),
            E.FileFormatError,
            "mapping",
        )
    )
    add(
        Case(
            "plan",
            "OptimizerConfig missing",
            lambda: cssdf.OptimizerConfig.from_yaml(env / "none.yaml"),
            E.MissingFileError,
            "none.yaml",
        )
    )

    # ---- SafeMPC
    M = cssdf.SafeMPC
    for what, kw, err, name in (
        ("horizon 0", {"horizon": 0}, E.InvalidInputError, "horizon"),
        ("horizon 2.5", {"horizon": 2.5}, E.InvalidInputError, "horizon"),
        ("dt 0", {"dt": 0.0}, E.InvalidInputError, "dt"),
        ("dt NaN", {"dt": float("nan")}, E.InvalidInputError, "dt"),
        ("gamma 0", {"gamma": 0.0}, E.InvalidInputError, "gamma"),
        ("gamma -1", {"gamma": -1.0}, E.InvalidInputError, "gamma"),
        (
            "max_distance below gamma + dt |u_max|",
            {"horizon": 5, "dt": 0.02, "max_distance": 0.01},
            E.InvalidInputError,
            "max_distance",
        ),
        ("max_distance NaN", {"max_distance": float("nan")}, E.InvalidInputError, "max_distance"),
        ("Q negative", {"Q": -np.eye(2)}, E.InvalidInputError, "Q"),
        ("R negative", {"R": -np.eye(2)}, E.InvalidInputError, "R"),
        ("Q not symmetric", {"Q": np.array([[1.0, 1.0], [0.0, 1.0]])}, E.InvalidInputError, "Q"),
        ("Q wrong shape", {"Q": np.eye(3)}, E.ShapeError, "Q"),
        ("Q NaN", {"Q": np.diag([np.nan, 1.0])}, E.NonFiniteInputError, "Q"),
        ("Q str", {"Q": "identity"}, E.InvalidInputError, "Q"),
        ("u_max (3,)", {"u_max": np.ones(3)}, E.ShapeError, "u_max"),
        ("u_max str", {"u_max": "fast"}, E.InvalidInputError, "u_max"),
        ("u_max 0", {"u_max": 0.0}, E.InvalidInputError, "u_max"),
        ("u_max -inf", {"u_max": -np.inf}, E.InvalidInputError, "u_max"),
        ("minima -1", {"minima": -1}, E.InvalidInputError, "minima"),
        ("lookahead 0", {"lookahead": 0.0}, E.InvalidInputError, "lookahead"),
        ("stall_solver unknown", {"stall_solver": "ipopt"}, E.InvalidInputError, "stall_solver"),
        ("max_iter 0", {"max_iter": 0}, E.InvalidInputError, "max_iter"),
    ):
        add(Case("SafeMPC", what, lambda kw=kw: M(f, **kw), err, name))
    add(Case("SafeMPC", "field a name", lambda: M("planar2"), E.InvalidInputError, "field"))
    add(
        Case(
            "SafeMPC",
            "u_max one number for every joint",
            lambda: M(f, horizon=1, u_max=1.5),
            check=lambda m: np.allclose(m.u_max, 1.5),
        )
    )
    mpc = M(f, horizon=1, lookahead=None)
    for what, args, err, name in (
        ("q wrong dof", (np.zeros(3), goal, pts), E.DofMismatchError, "q"),
        ("q NaN", (np.array([np.nan, 0]), goal, pts), E.NonFiniteInputError, "q"),
        ("q str", ("home", goal, pts), E.InvalidInputError, "q"),
        ("reference str", (q0, "goal", pts), E.InvalidInputError, "reference"),
        ("reference wrong shape", (q0, np.zeros((3, 2)), pts), E.ShapeError, "reference"),
        ("reference NaN", (q0, np.array([np.nan, 0]), pts), E.NonFiniteInputError, "reference"),
        ("reference None", (q0, None, pts), E.InvalidInputError, "reference"),
        ("points str", (q0, goal, "cloud"), E.InvalidInputError, "points"),
        ("points 3-D", (q0, goal, np.zeros((3, 3))), E.PointDimensionError, "points"),
        ("points overflow", (q0, goal, np.full((3, 2), BIG)), E.NonFiniteInputError, "points"),
        ("points complex", (q0, goal, np.zeros((3, 2), complex)), E.InvalidInputError, "points"),
    ):
        add(Case("SafeMPC.step", what, lambda args=args: mpc.step(*args), err, name))
    add(
        Case(
            "SafeMPC.step",
            "points with NaN rows: dropped (documented)",
            lambda: mpc.step(q0, goal, np.r_[pts, [[np.nan, 1.0]]]),
            check=lambda u: u.shape == (2,) and np.all(np.isfinite(u)),
        )
    )
    add(
        Case(
            "SafeMPC.step",
            "points empty: nothing seen",
            lambda: mpc.step(q0, goal, np.zeros((0, 2))),
            check=lambda u: u.shape == (2,),
        )
    )
    add(
        Case(
            "SafeMPC.step",
            "cloud size changes every step",
            lambda: [mpc.step(q0, goal, wall[: 5 + 7 * k]) for k in range(4)],
            check=lambda us: all(u.shape == (2,) for u in us),
        )
    )

    # ---- scenes and problems
    sc = cssdf.Scene.benchmark("box")
    for what, sp, name in (
        ("spacing 0", 0.0, "spacing"),
        ("spacing -1", -1.0, "spacing"),
        ("spacing NaN", float("nan"), "spacing"),
        ("spacing str", "fine", "spacing"),
        ("spacing 1e-4: too many points", 1e-4, "points"),
    ):
        add(Case("Scene.point_cloud", what, lambda sp=sp: sc.point_cloud(sp), E.InvalidInputError, name))
    add(Case("Scene.benchmark", "unknown", lambda: cssdf.Scene.benchmark("boxx"), E.UnknownBenchmarkError, "boxx"))
    add(
        Case(
            "Scene.from_yaml",
            "missing",
            lambda: cssdf.Scene.from_yaml(env / "none.yaml"),
            E.MissingFileError,
            "none.yaml",
        )
    )
    add(
        Case(
            "Scene.from_yaml",
            "corrupt",
            lambda: cssdf.Scene.from_yaml(env / "corrupt.yaml"),
            E.FileFormatError,
            "corrupt.yaml",
        )
    )
    # ---- cssdf.ik on planar2 (a position target): target forms, options
    for what, target, err, names in (
        ("target None", None, E.InvalidInputError, "target"),
        ("target string", "1 2", E.InvalidInputError, "target"),
        ("target NaN", np.array([np.nan, 1.0]), E.NonFiniteInputError, "target"),
        ("target 3 numbers on a planar robot", np.zeros(3), E.ShapeError, "target"),
        ("target 4x4 on a planar robot", np.eye(4), E.InvalidInputError, "planar robot"),
        ("target a Pose of wrong shape", cssdf.Pose(np.zeros(2)), E.ShapeError, "position"),
    ):
        add(Case("ik", what, lambda t=target: cssdf.ik(f, t), err, names))
    for what, kw, names in (
        ("unknown frame", {"frame": "hand"}, "valid frames"),
        ("seeds 0", {"seeds": 0}, "seeds"),
        ("margin NaN", {"margin": float("nan")}, "margin"),
        ("position_tol 0", {"position_tol": 0.0}, "position_tol"),
        ("max_solutions bool", {"max_solutions": True}, "max_solutions"),
        ("near wrong dof", {"near": np.zeros(3)}, "near"),
        ("scene not a Scene", {"scene": "shelf"}, "scene"),
        ("points wrong dim", {"points": np.zeros((4, 3))}, "points"),
    ):
        add(Case("ik", what, lambda kw=kw: cssdf.ik(f, np.array([3.0, 3.0]), **kw), E.InvalidInputError, names))
    add(Case("ik", "unreachable", lambda: cssdf.ik(f, np.array([9.0, 0.0]), seeds=4), check=lambda r: not r.success))
    add(Case("load_problems", "None", lambda: cssdf.load_problems(None), E.InvalidInputError, "load_problems"))
    add(
        Case(
            "load_problems",
            "unknown name",
            lambda: cssdf.load_problems("robometric"),
            E.UnknownBenchmarkError,
            "robometric",
        )
    )
    add(
        Case(
            "load_problems",
            "corrupt file",
            lambda: cssdf.load_problems(env / "corrupt.yaml"),
            E.FileFormatError,
            "corrupt.yaml",
        )
    )

    # ---- files: fields, datasets, configs
    add(Case("load_field", "unknown name", lambda: load_field("pandaa"), E.UnknownRobotError, "pandaa"))
    add(
        Case(
            "load_field",
            "missing file",
            lambda: load_field(str(env / "none" / "model.json")),
            E.MissingFileError,
            "none",
        )
    )
    add(
        Case(
            "load_field",
            "model.json without robot / net",
            lambda: load_field(env / "bad_model"),
            E.FileFormatError,
            "robot",
        )
    )
    add(
        Case("load_field", "model.json not JSON", lambda: load_field(env / "not_json"), E.FileFormatError, "model.json")
    )
    add(
        Case(
            "load_field",
            "another robot's field",
            lambda: load_field("planar2", robot=cssdf.load_robot("panda")),
            E.RobotModelError,
            "planar2",
        )
    )
    add(
        Case(
            "ShardDataset", "manifest without robot", lambda: ShardDataset(env / "no_robot"), E.FileFormatError, "robot"
        )
    )
    add(
        Case(
            "ShardDataset",
            "manifest without shards",
            lambda: ShardDataset(env / "no_shards"),
            E.FileFormatError,
            "shards",
        )
    )
    add(Case("ShardDataset", "missing folder", lambda: ShardDataset(env / "none"), E.MissingFileError, "manifest.json"))
    add(
        Case(
            "BuildConfig",
            "robot None",
            lambda: BuildConfig(robot=None, out=str(env / "b")),
            E.InvalidInputError,
            "robot",
        )
    )
    add(Case("BuildConfig", "out 7", lambda: BuildConfig(robot="panda", out=7), E.InvalidInputError, "out"))
    add(
        Case(
            "BuildConfig",
            "budget 0",
            lambda: BuildConfig(robot="panda", out="o", budget_hours=0),
            E.InvalidInputError,
            "budget_hours",
        )
    )
    add(
        Case(
            "BuildConfig",
            "workers -1",
            lambda: BuildConfig(robot="panda", out="o", workers=-1),
            E.InvalidInputError,
            "workers",
        )
    )
    add(
        Case(
            "BuildConfig", "width 0", lambda: BuildConfig(robot="panda", out="o", width=0), E.InvalidInputError, "width"
        )
    )
    add(
        Case(
            "BuildConfig",
            "device tpu",
            lambda: BuildConfig(robot="panda", out="o", device="tpu"),
            E.InvalidInputError,
            "device",
        )
    )
    add(
        Case(
            "BuildConfig",
            "lock a list",
            lambda: BuildConfig(robot="panda", out="o", lock=["j=1"]),
            E.InvalidInputError,
            "lock",
        )
    )
    add(
        Case(
            "BuildConfig",
            "unknown key",
            lambda: BuildConfig.from_dict({"robot": "x", "out": "o", "budget": 1}),
            E.InvalidInputError,
            "budget",
        )
    )
    add(Case("BuildConfig", "from_dict a list", lambda: BuildConfig.from_dict(["robot"]), E.InvalidInputError, "dict"))
    add(
        Case(
            "BuildConfig",
            "corrupt YAML",
            lambda: BuildConfig.from_yaml(env / "corrupt.yaml"),
            E.FileFormatError,
            "build config",
        )
    )
    add(Case("build", "a dict", lambda: build({"robot": "panda", "out": "o"}), E.InvalidInputError, "BuildConfig"))
    add(
        Case(
            "build",
            "out under a file",
            lambda: build(BuildConfig(robot="panda", out=str(env / "a_file" / "b"))),
            E.UnwritablePathError,
            "a_file",
        )
    )
    if not torch.cuda.is_available():
        add(
            Case(
                "build",
                "device cuda without CUDA: said first",
                lambda: build(BuildConfig(robot="panda", out=str(env / "c"), device="cuda")),
                E.InvalidInputError,
                "cuda",
            )
        )

    # ---- the CLI: exit code 2 and one line naming the problem, no traceback
    def cli(what, *argv, names):
        add(
            Case(
                "cli",
                what,
                lambda argv=argv: _cli(*argv),
                check=lambda r, names=names: (
                    r[0] == 2 and r[1].startswith("cssdf: error:") and names in r[1] and "Traceback" not in r[1]
                ),
            )
        )

    f_out = str(env / "a_file" / "x")
    cli(
        "plan --out under a file",
        "plan",
        "--robot",
        "planar2",
        "--start",
        "0,0",
        "--goal",
        "1,0",
        "--out",
        f_out + ".json",
        names="a_file",
    )
    cli(
        "plan --out unwritable",
        "plan",
        "--robot",
        "planar2",
        "--start",
        "0,0",
        "--goal",
        "1,0",
        "--out",
        "/proc/cssdf/x.json",
        names="/proc/cssdf",
    )
    cli("build --out under a file", "build", "panda", "--out", f_out, names="a_file")
    cli(
        "generate --out under a file",
        "generate",
        "--robot",
        "planar2",
        "--samples",
        "10",
        "--out",
        f_out,
        names="a_file",
    )
    cli("demo --out under a file", "demo", "--out", f_out, names="a_file")
    cli(
        "export --out under a file",
        "export",
        "--model",
        "planar2",
        "--format",
        "torchscript",
        "--out",
        f_out + ".pt",
        names="a_file",
    )
    cli("build --lock foo", "build", "panda", "--out", str(env / "b"), "--lock", "foo", names="--lock")
    cli("build --lock j=x", "build", "panda", "--out", str(env / "b"), "--lock", "j=x", names="--lock")
    cli("spherize --lock =1", "spherize", "panda", "--out", str(env / "s.yaml"), "--lock", "=1", names="--lock")
    cli(
        "build --config corrupt",
        "build",
        "panda",
        "--out",
        str(env / "b"),
        "--config",
        str(env / "corrupt.yaml"),
        names="corrupt.yaml",
    )
    cli(
        "plan --scene corrupt",
        "plan",
        "--robot",
        "panda",
        "--scene",
        str(env / "corrupt.yaml"),
        "--start",
        "0,0,0,0,0,0,0",
        "--goal",
        "0,0,0,0,0,0,0",
        "--out",
        str(env / "p.json"),
        names="corrupt.yaml",
    )
    cli(
        "train manifest without robot", "train", "--data", str(env / "no_robot"), "--out", str(env / "t"), names="robot"
    )
    cli(
        "plan --robot planar2 --model panda",
        "plan",
        "--robot",
        "planar2",
        "--model",
        "panda",
        "--start",
        "0,0",
        "--goal",
        "1,0",
        "--out",
        str(env / "p.json"),
        names="--model panda",
    )
    cli(
        "plan --cloud of another dimension",
        "plan",
        "--robot",
        "planar2",
        "--cloud",
        str(env / "cloud_3d.npy"),
        "--start",
        "0,0",
        "--goal",
        "1,0",
        "--out",
        str(env / "p.json"),
        names="points",
    )
    cli(
        "plan --start not numbers",
        "plan",
        "--robot",
        "planar2",
        "--start",
        "a,b",
        "--goal",
        "1,0",
        "--out",
        str(env / "p.json"),
        names="--start",
    )
    cli("info unknown robot", "info", "pandaa", names="pandaa")
    return cases


def _verdict(case: Case) -> tuple[str, str]:
    """``(verdict, detail)``: verdict 'typed' / 'documented' when the case holds, else 'FAIL'."""
    try:
        out = case.call()
    except Exception as exc:  # noqa: BLE001 - the verdict is what was raised
        if case.error is None:
            return "FAIL", f"raised {type(exc).__name__}: {exc}"
        if not isinstance(exc, case.error):
            return "FAIL", f"raised {type(exc).__name__}: {exc} (expected {case.error.__name__})"
        if not isinstance(exc, errors.CssdfError):
            return "FAIL", f"{type(exc).__name__} is not a cssdf.errors type"
        if case.names not in str(exc):
            return "FAIL", f"message does not name {case.names!r}: {exc}"
        return "typed", ""
    if case.error is not None:
        return "FAIL", f"returned {out!r:.200} (expected {case.error.__name__})"
    if case.check is not None and not case.check(out):
        return "FAIL", f"returned {out!r:.300}, not the documented result"
    return "documented", ""


def test_every_entry_point_with_bad_input(planar_field, env, capsys):
    cases = _cases(planar_field, env)
    verdicts = [(c, *_verdict(c)) for c in cases]
    planar_field.engine, planar_field.margin = "auto", 0.0  # the rows that try to set them must have left them
    failed = [f"{c.entry} / {c.what}: {d}" for c, v, d in verdicts if v == "FAIL"]
    counts = {v: sum(1 for _, w, _ in verdicts if w == v) for v in ("typed", "documented", "FAIL")}
    with capsys.disabled():
        print(
            f"\nbad-input fuzz: {len(cases)} inputs over {len({c.entry for c in cases})} entry points: "
            f"{counts['typed']} typed errors, {counts['documented']} documented results, {counts['FAIL']} failed"
        )
    assert not failed, "\n".join(failed)
    assert len(cases) >= 200


def test_a_failed_setter_keeps_the_old_value(planar_field):
    for attr, bad in (("engine", "fast"), ("margin", -1.0), ("fixed_links", 1), ("reach_filter", "yes")):
        old = getattr(planar_field, attr)
        with pytest.raises(errors.InvalidInputError, match=attr):
            setattr(planar_field, attr, bad)
        assert getattr(planar_field, attr) == old


# ---------------------------------------------------------------- the issue's wrong answers, one test each
def test_mpc_refuses_a_truncation_a_step_can_cross(planar_field):
    """A truncation below gamma + dt |u_max| let 8 steps collide while every step said solved: refused."""
    with pytest.raises(
        errors.InvalidInputError, match=r"^max_distance must exceed gamma \+ dt \|u_max\| = 0\.1066 rad"
    ):
        cssdf.SafeMPC(planar_field, horizon=5, dt=0.02, max_distance=0.01)
    m = cssdf.SafeMPC(planar_field, horizon=5, dt=0.02)  # the default is above the bound at any dt
    assert m.max_distance > m.gamma + m.dt * float(np.linalg.norm(m.u_max))
    slow = cssdf.SafeMPC(planar_field, horizon=1, dt=0.2, lookahead=None)
    assert slow.max_distance == pytest.approx(slow.gamma + 2 * 0.2 * float(np.linalg.norm(slow.u_max)))


def test_mpc_weights_must_be_positive_semidefinite(planar_field):
    with pytest.raises(
        errors.InvalidInputError,
        match=r"^Q must be positive semi-definite \(a cost weight\), its smallest eigenvalue is -1$",
    ):
        cssdf.SafeMPC(planar_field, Q=-np.eye(2))
    with pytest.raises(errors.InvalidInputError, match=r"^R must be positive semi-definite"):
        cssdf.SafeMPC(planar_field, R=-np.eye(2))
    cssdf.SafeMPC(
        planar_field, horizon=1, Q=np.diag([1.0, 0.0]), R=np.zeros(2), lookahead=None
    )  # semi-definite is fine


@pytest.mark.parametrize("engine", ["torch", "compiled"])
def test_far_outside_the_limits_one_finite_answer(engine):
    """Beyond ``cap`` outside the limits the self term answers, -|q - clip(q)|, on both engines, for every
    finite float32 q (1e20 once gave +cap / FAR on torch and -inf on the compiled engine)."""
    f = cssdf.load_field("panda")
    f.engine = engine
    home = f.robot.home.numpy().astype(np.float64)
    cloud = np.array([[0.4, 0.0, 0.4], [0.5, 0.1, 0.3]], np.float32)
    hi = float(f.robot.upper[-1])
    for v in (1e19, 1e20, 3e38):
        q = home.copy()
        q[-1] = v
        r = f.query(q.astype(np.float32), cloud)
        assert float(r.distance) == pytest.approx(-(v - hi), rel=1e-6) and int(r.index) == -1
        assert np.array_equal(r.gradient, np.r_[np.zeros(6), -1.0].astype(np.float32))
        assert np.allclose(f.pointwise(q.astype(np.float32), cloud), -(v - hi), rtol=1e-6)
    q = home.copy()
    q[-1] = hi + 20.0  # 20 rad out, beyond cap (16.9 rad)
    r = f.query(q.astype(np.float32), cloud)
    assert float(r.distance) == pytest.approx(-20.0, abs=1e-4) and int(r.index) == -1
    with pytest.raises(errors.NonFiniteInputError, match=r"^q holds 1e\+300, beyond float32's range"):
        f.query(np.full(7, 1e300))


def test_one_rule_for_values_that_overflow_float32(planar_field):
    msg = r"^points holds 1e\+300, beyond float32's range"
    with pytest.raises(errors.NonFiniteInputError, match=msg):
        planar_field.query(np.zeros(2), np.full((3, 2), 1e300))
    with pytest.raises(errors.NonFiniteInputError, match=msg):
        cssdf.plan(planar_field, [0, 0], [1, 0], np.full((3, 2), 1e300))
    with pytest.raises(errors.NonFiniteInputError, match=msg):
        cssdf.SafeMPC(planar_field, horizon=1, lookahead=None).step(np.zeros(2), np.ones(2), np.full((3, 2), 1e300))


def test_point_cloud_size_is_refused_before_it_is_made():
    with pytest.raises(errors.InvalidInputError, match=r"^spacing 0\.0001 m would give about 6\.44e\+08 points"):
        cssdf.Scene.benchmark("box").point_cloud(1e-4)
    n = len(cssdf.Scene.benchmark("box").point_cloud(0.02))
    assert 0 < n <= 2_000_000


def test_cli_unwritable_out_loses_nothing(env, tmp_path):
    """An --out that cannot be written is refused before any work; nothing is left behind."""
    before = sorted(os.listdir(env))
    code, err = _cli(
        "plan", "--robot", "planar2", "--start", "0,0", "--goal", "1,0", "--out", str(env / "a_file" / "x.json")
    )
    assert (
        code == 2
        and err == f"cssdf: error: --out {env / 'a_file' / 'x.json'}: {env / 'a_file'} is a file, not a folder\n"
    )
    assert sorted(os.listdir(env)) == before
