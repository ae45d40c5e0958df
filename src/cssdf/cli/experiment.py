"""``cssdf experiment NAME`` and ``cssdf bench NAME``: every experiment and benchmark, one entry each.

``ablation``, ``planning`` and ``mpc`` have their flags here; the others are measurements with their own
argument parsers (their modules' ``main``), run as ``cssdf experiment NAME [ARGS...]``; the
``python -m cssdf.experiments.NAME`` forms stay as aliases.
"""

from __future__ import annotations

import argparse
import importlib

from ..experiments.controller_flags import add_mpc_run_flags  # a light module: no controller imported

# measurements with their own parser: name -> (module, what it measures)
FORWARDED = {
    "baseline-settings": (
        "cssdf.experiments.baseline_settings",
        "the parameter check behind CHOMP's and STOMP's defaults (results/baseline_settings_panda.md)",
    ),
    "answer-digest": (
        "cssdf.experiments.answer_digest",
        "hash the shipped fields' answers (a refactor must leave them unchanged)",
    ),
    "coarse-copy": (
        "cssdf.experiments.coarse_copy",
        "a moving cloud's coarse copy beside the cloud in the MPC: network rows and error",
    ),
    "culling-routes": (
        "cssdf.experiments.culling_routes",
        "which culling route decides how many points (results/culling_routes.md)",
    ),
    "escape": ("cssdf.experiments.escape", "escape runs of the MPC from a cornered start"),
    "ik": ("cssdf.experiments.ik_table", "cssdf.ik beside roboplan's SimpleIk near obstacles (results/ik_panda.md)"),
    "label-audit": ("cssdf.experiments.label_audit", "the exact labels against brute force (results/label_audit.md)"),
    "net-choices": (
        "cssdf.experiments.net_choices",
        "the network choices of the build recipe (results/net_choices.md)",
    ),
    "mbm-planning": (
        "cssdf.experiments.mbm_planning",
        "ours and roboplan on MotionBenchMaker's problems and sensor clouds (results/planning_mbm.md)",
    ),
    "mpc-sweep": ("cssdf.experiments.mpc_sweep", "the safe MPC's H sweep, every robot and the peer, from run logs"),
    "oink-peer": ("cssdf.experiments.oink_peer", "roboplan's Oink one-step QP on the MPC experiment's Panda runs"),
    "oracle-effort": ("cssdf.experiments.oracle_effort", "the oracle's effort per sample (results/oracle_effort.md)"),
    "oracle-validation": (
        "cssdf.experiments.oracle_validation",
        "the oracle against a brute-force grid (results/oracle_validation.md)",
    ),
    "perturb": ("cssdf.experiments.perturb", "MPC runs replayed with perturbed sensing"),
    "planning-peers": (
        "cssdf.experiments.planning_peers",
        "ours beside roboplan on the Panda problems (results/planning_peers_panda.md)",
    ),
}


def _experiment(args: argparse.Namespace) -> int:
    from ..experiments.ablation import AblationConfig, run_ablation  # lazy: import time of the CLI

    cfg = AblationConfig(robot=args.robot, sizes=tuple(args.sizes), epochs=args.epochs, workdir=args.workdir)
    path = run_ablation(cfg, out=args.out)
    print(f"wrote {path}")
    return 0


def _experiment_planning(args: argparse.Namespace) -> int:
    from ..experiments.planning import (
        COMPARED,
        PlanningExperimentConfig,
        run_planning_experiment,
    )  # lazy: import time of the CLI
    from ..experiments.planning_baselines import FAMILIES, drake_installed  # lazy: import time of the CLI

    n = args.problems or (100 if args.robot == "planar2" else 205)
    if args.compare is not None:
        compare = tuple(args.compare)
    elif args.robot == "panda":
        compare = (*COMPARED, *FAMILIES)
        if not drake_installed():
            compare = tuple(c for c in compare if c != "drake-kto")
            print("cssdf: drake-kto left out: drake is not installed (pip install 'drake==1.51.1')")
    else:  # planar: the length reference, and the baselines that take a 2-D robot
        compare = ("InformedRRTstar", "chomp", "stomp")
    cfg = PlanningExperimentConfig(
        robot=args.robot,
        problems=n,
        seed=args.seed,
        time_limit=args.time_limit,
        compare=compare,
        compare_every=args.compare_every,
        out=args.out,
        problem_file=args.problem_file,
    )
    path = run_planning_experiment(cfg)
    print(f"wrote {path}")
    return 0


def _experiment_mpc(args: argparse.Namespace) -> int:
    from ..experiments.controller_flags import controller_keywords  # lazy: import time of the CLI
    from ..experiments.mpc import run_mpc_experiment  # lazy: import time of the CLI

    path = run_mpc_experiment(
        args.robot,
        runs=args.runs,
        horizons=tuple(args.horizons),
        seed=args.seed,
        out=args.out,
        runs_long=args.runs_long,
        table_from_log=args.table_from_log is not None,
        logs=tuple(args.table_from_log or ()),
        controller=controller_keywords(args),
        only=tuple(args.only or ()),
    )
    print(f"wrote {path}")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ..bench.__main__ import main as bench_main  # lazy: import time of the CLI

    return bench_main([args.name, "--out", args.out])


# top-level commands with their own parser (``cssdf NAME ARGS...``): name -> module
FORWARDED_COMMANDS = {"relabel": "cssdf.data.relabel", "package": "cssdf.build.evaluate"}


def forwarded_main(argv: list[str]):
    """A command whose module parses its own arguments (``cssdf experiment NAME ARGS...`` of ``FORWARDED``,
    ``cssdf NAME ARGS...`` of ``FORWARDED_COMMANDS``): ``(its main, ARGS)``, else None. argparse cannot hand
    a subcommand's ``--help`` to another parser, so these are picked before it."""
    if len(argv) >= 2 and argv[0] == "experiment" and argv[1] in FORWARDED:
        return importlib.import_module(FORWARDED[argv[1]][0]).main, argv[2:]
    if argv[:1] and argv[0] in FORWARDED_COMMANDS:
        return importlib.import_module(FORWARDED_COMMANDS[argv[0]]).main, argv[1:]
    return None


def add_experiment_commands(sub) -> None:
    bn = sub.add_parser("bench", help="run one benchmark (as make bench does), e.g. latency")
    bn.add_argument("name")
    bn.add_argument("--out", default="results")
    bn.set_defaults(func=_bench)

    ex = sub.add_parser(
        "experiment", help="reproduce a table of the paper, or run one of the measurements the docs cite"
    )
    exs = ex.add_subparsers(dest="experiment", required=True)
    ab = exs.add_parser("ablation", help="data-strategy and loss ablation (paper Table ablation)")
    ab.add_argument("--robot", default="planar2")
    ab.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000])
    ab.add_argument("--epochs", type=int, default=200)
    ab.add_argument("--workdir", default="data/ablation")
    ab.add_argument("--out", default=None, help="default: results/ablation_<robot>.md")
    ab.set_defaults(func=_experiment)
    pl = exs.add_parser(
        "planning", help="planning tables: ours vs OMPL on saved problems (paper Tables planar / 7-DoF)"
    )
    pl.add_argument("--robot", default="planar2", choices=["planar2", "panda"])
    pl.add_argument("--problems", type=int, default=None, help="default: 100 (planar2), 205 (panda)")
    pl.add_argument("--time-limit", type=float, default=5.0, help="s, sampling stage and first-solution planners")
    pl.add_argument(
        "--compare",
        nargs="*",
        default=None,
        metavar="NAME",
        help="comparison planners: OMPL planner names and the baselines chomp, stomp, drake-kto "
        "(default: every one the robot takes)",
    )
    pl.add_argument(
        "--compare-every",
        type=int,
        default=1,
        help="run the OMPL comparison planners on every k-th problem (the baselines on every one)",
    )
    pl.add_argument("--seed", type=int, default=0)
    pl.add_argument("--out", default="results")
    pl.add_argument(
        "--problem-file",
        help="a problem set to plan (cssdf problems make motionbenchmaker ...); outputs named by its file's stem",
    )
    pl.set_defaults(func=_experiment_planning)
    mp = exs.add_parser(
        "mpc", help="safe MPC among a moving obstacle for H = 1, 10, 50, 100 (paper Table MPC online control)"
    )
    add_mpc_run_flags(mp)
    mp.add_argument(
        "--table-from-log",
        nargs="*",
        metavar="LOG",
        default=None,
        help="run nothing: write OUT/mpc_ROBOT.md from these run logs as they stand (default OUT/mpc_ROBOT.jsonl); "
        "LOG:H[,H...] takes only those horizons of a log; each horizon from one log",
    )
    mp.set_defaults(func=_experiment_mpc)
    for name, (_, what) in FORWARDED.items():
        fw = exs.add_parser(name, help=what, add_help=False)
        fw.add_argument("args", nargs=argparse.REMAINDER, help="its own arguments (cssdf experiment NAME --help)")
