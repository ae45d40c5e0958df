"""The ``cssdf`` command line, one module per command group: this one (``info``, ``spherize``,
``generate``, ``relabel``, ``package``, ``warmup``, ``demo``), ``net.py`` (``train``, ``eval``, ``export``),
``plan.py``, ``problems.py``, ``view.py``, ``build.py``, ``experiment.py`` (``experiment NAME``, ``bench
NAME``). Each command imports what it runs when it runs (``# lazy: import time``): ``cssdf --help`` loads
no field, oracle or planner."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .build import add_build_command, parse_locks
from .experiment import add_experiment_commands, forwarded_main
from .net import add_net_commands
from .plan import add_plan_command
from .problems import add_problems_command
from .view import add_view_command
from .._io import writable_path
from ..errors import CssdfError, MissingDependencyError


def _info(args: argparse.Namespace) -> int:
    from ..robots.registry import load_robot  # lazy: import time of the CLI

    print(load_robot(args.robot, srdf=args.srdf, spheres=args.spheres).summary())
    return 0


def _spherize(args: argparse.Namespace) -> int:
    from ..geometry.spherize import SphereFitConfig, fit_link_spheres  # lazy: import time of the CLI
    from ..robots.sphere_file import write_spheres  # lazy: import time of the CLI
    from ..robots.urdf import load_urdf_model  # lazy: import time of the CLI

    cfg = SphereFitConfig.from_yaml(args.config) if args.config else SphereFitConfig()
    if args.budget is not None:
        cfg = SphereFitConfig(**{**cfg.__dict__, "budget": args.budget})
    from ..robots.registry import registered_urdf  # lazy: import time of the CLI

    urdf, locked = registered_urdf(args.urdf)  # a registered name stands for its URDF and locked joints
    locked.update(parse_locks(args.lock))
    um = load_urdf_model(urdf, locked=locked)
    t0 = time.perf_counter()
    res = fit_link_spheres(um, cfg, progress=args.verbose)
    dt = time.perf_counter() - t0
    print(f"{'link':<20s} {'spheres':>7s} {'protrusion mm':>13s} {'coverage':>9s} {'volume excess':>13s}")
    for r in res.reports:
        print(f"{r.link:<20s} {r.count:>7d} {r.max_protrusion_mm:>13.3f} {r.coverage:>9.5f} {r.volume_excess:>13.1%}")
    print(f"total {res.count} spheres, max protrusion {res.max_protrusion_mm:.3f} mm, {dt:.1f} s")
    comment = (
        f"Fitted by: cssdf spherize {args.urdf} --out {args.out} --budget {cfg.budget} "
        + " ".join(f"--lock {kv}" for kv in args.lock)
        + f"\nConservative: max protrusion of {cfg.report_samples} fresh surface samples per link "
        f"{res.max_protrusion_mm:.3f} mm (hulls of the collision geometry)."
    )
    write_spheres(args.out, res.spheres, robot=Path(args.urdf).stem, comment=comment)
    print(f"wrote {args.out}")
    return 0


def _generate(args: argparse.Namespace) -> int:
    import numba

    from ..data.generate import GenerateConfig, generate  # lazy: import time of the CLI
    from ..robots.registry import load_robot  # lazy: import time of the CLI

    if args.workers:
        numba.set_num_threads(args.workers)
    cfg = GenerateConfig(
        samples=args.samples,
        strategy=args.strategy,
        labels=args.labels,
        seed=args.seed,
        shard_size=args.shard_size,
        knn=args.knn,
        box=args.box,
        group_size=args.group_size,
    )
    doc = generate(load_robot(args.robot), args.out, cfg, repair=args.repair, ray=args.ray, workers=args.workers)
    run = doc.get("last_run", {})
    print(
        f"{doc['counts']['samples']} samples in {doc['counts']['shards']} shards at {args.out}: "
        f"BSR {100 * doc['bsr']:.2f} %, class ratio (colliding) {100 * doc['class_ratio']:.2f} %"
        + (f", {run['samples_per_s']:.0f} samples/s this run" if run else "")
    )
    return 0


def _warmup(args: argparse.Namespace) -> int:
    from .warmup_kernels import warm_up  # lazy: import time of the CLI (the field and the oracle)

    warm_up()
    return 0


def _demo(args: argparse.Namespace) -> int:
    from ..experiments.demo import run_demo  # lazy: import time of the CLI

    demo = run_demo(Path(args.out))
    from ..viewer.recordings import record_demo  # lazy: import time of the CLI

    try:
        paths = record_demo(demo, Path(args.out))
    except MissingDependencyError as exc:  # no view extra: the rest of the demo stands
        print(f"viewer recordings skipped: {exc}")
        return 0
    print("wrote " + " and ".join(map(str, paths)) + " (the viewer's recordings: open from disk in a browser)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cssdf", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="print a robot's summary")
    info.add_argument("robot", help="registered name (planar2, panda) or a URDF path")
    info.add_argument("--srdf")
    info.add_argument("--spheres")
    info.set_defaults(func=_info)

    sph = sub.add_parser("spherize", help="fit conservative collision spheres to a URDF's collision meshes")
    sph.add_argument("urdf", help="a URDF path, or a registered robot name (panda) for its URDF")
    sph.add_argument("--srdf", help="accepted for symmetry with load_robot; fitting uses geometry only")
    sph.add_argument("--out", required=True)
    sph.add_argument("--budget", type=int, help="total number of spheres (default 64)")
    sph.add_argument("--config", help="YAML file of SphereFitConfig fields")
    sph.add_argument("--lock", action="append", default=[], metavar="JOINT=VALUE", help="freeze a joint")
    sph.add_argument("--verbose", action="store_true")
    sph.set_defaults(func=_spherize)

    gen = sub.add_parser("generate", help="generate a sharded, labelled dataset (resumes after a kill)")
    gen.add_argument("--robot", required=True)
    gen.add_argument("--samples", type=int, required=True)
    gen.add_argument("--out", required=True)
    gen.add_argument("--strategy", default="complete", help="uniform | balanced | complete")
    gen.add_argument("--labels", default="exact", help="exact | paper")
    gen.add_argument("--workers", type=int, default=0, help="threads for labelling (default: all cores)")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--shard-size", type=int, default=50_000)
    gen.add_argument("--knn", default="ckdtree", help="boundary-mining index: ckdtree | hnsw (needs faiss-cpu)")
    gen.add_argument("--group-size", type=int, default=16, help="configurations per point p (default 16)")
    gen.add_argument("--box", default="extended", help="q sampling box: extended (paper) | limits")
    gen.add_argument("--repair", action="store_true", help="set corrupt shards aside and regenerate them")
    gen.add_argument(
        "--ray",
        help=(
            "shards as Ray tasks: auto (a local instance of --workers CPUs) "
            "or a cluster address HOST:PORT (extra cssdf[ray])"
        ),
    )
    gen.set_defaults(func=_generate)

    add_net_commands(sub)
    add_experiment_commands(sub)

    add_plan_command(sub)
    add_problems_command(sub)
    add_view_command(sub)

    add_build_command(sub)

    rl = sub.add_parser(
        "relabel",
        help="relabel a held-out folder at its stored float32 inputs (python -m cssdf.data.relabel)",
        add_help=False,
    )
    rl.add_argument("args", nargs=argparse.REMAINDER, help="its own arguments (cssdf relabel --help)")

    warm = sub.add_parser(
        "warmup", help="compile the CPU kernels once, into the on-disk cache (make does it at install)"
    )
    warm.set_defaults(func=_warmup)

    demo = sub.add_parser("demo", help="the main job on shipped defaults")
    demo.add_argument("--out", default="out/demo")
    demo.set_defaults(func=_demo)
    return p


def _kept(args: argparse.Namespace) -> str:
    """What an interrupted command left on disk, in one line: long jobs write atomically as they go."""
    from .._io import read_json  # lazy: import time of the CLI
    from ..data.generate import MANIFEST  # lazy: import time of the CLI

    out = Path(getattr(args, "out", None) or ".")
    try:
        if args.command == "generate":
            doc = read_json(out / MANIFEST)
            n = sum(r["count"] for r in doc["shards"].values())
            return f"{len(doc['shards'])} finished shards ({n} samples) kept in {out}; rerun the same command to resume"
        if args.command == "train":
            doc = read_json(out / "state.json")
            return f"the state after epoch {doc.get('epoch', '?')} kept in {out}; rerun the same command to resume"
        if args.command == "build":
            doc = read_json(out / "build.json")
            done = [k for k, v in doc["stages"].items() if v["status"] == "done"]
            return (
                f"stages done ({', '.join(done) or 'none'}) and the partial one's work kept in {out}; "
                "rerun the same command to resume"
            )
    except (OSError, ValueError, KeyError):
        return f"nothing finished yet in {out}; rerun the same command to start again"
    return "nothing partial is left behind"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    forwarded = forwarded_main(argv)
    if forwarded is not None:
        run, rest = forwarded
        try:
            return int(run(rest) or 0)
        except CssdfError as exc:
            print(f"cssdf: error: {exc}", file=sys.stderr)
            return 2
    args = build_parser().parse_args(argv)
    try:
        for flag in ("out", "png"):  # an output nobody can write is said before any work is done
            if getattr(args, flag, None):
                writable_path(args.out if flag == "out" else args.png, f"--{flag}")
        return args.func(args)
    except CssdfError as exc:
        print(f"cssdf: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system refused a read or write the checks above could not foresee
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"cssdf: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\ncssdf {args.command}: interrupted; {_kept(args)}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
