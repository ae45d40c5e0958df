"""``cssdf experiment mpc-sweep``: the safe MPC's H sweep in one table, every robot's rows and the peer's
beside them, from the run logs of ``cssdf experiment mpc`` and ``cssdf experiment oink-peer`` (it runs
nothing).

Per row: runs, CF (1 / mean step time) and the step time's 99th percentile (the median run's and the
worst run's), runs with a collision and CR (share of steps in collision, the exact checker at every step
and between steps), goal reached after the obstacle passed, fallbacks and deadline hits (SafeMPC's
``last_info``), the paper's CF at that H (a GPU) and the issue's target.

    cssdf experiment mpc-sweep --log panda=results/mpc_panda_c/mpc_panda.jsonl ... \\
        --peer panda=results/mpc_oink/oink_panda.jsonl --out results/mpc_sweep.md
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np

from .._io import atomic_write_text
from .._tables import table_lines
from ..errors import FileFormatError, InvalidInputError
from .mpc_tables import PAPER, read_logs

TARGET_HZ = {1: 1000, 10: 500, 50: 200, 100: 200}  # the CF targets (2 cores), every robot
PEER_NAME = "roboplan Oink (one-step QP, collision barriers, ProxQP)"


def _label(command: str | None) -> str:
    """Our controller's row name: the default config, or the keys the logged command changes."""
    flags = [] if command is None else [f for f in command.split(" --")[1:] if f.split()[0] not in _JOB_FLAGS]
    return "cssdf SafeMPC (" + (", ".join(f"--{f}" for f in flags) or "default MPCConfig") + ")"


_JOB_FLAGS = ("robot", "runs", "runs-long", "horizons", "seed", "only", "out", "lookahead")


def _ours(robot: str, logs: list) -> list[list[str]]:
    out = []
    for row in sorted(read_logs(logs), key=lambda r: r.H):
        eps = row.episodes
        steps = sum(e.steps for e in eps)
        loop = float(np.mean(np.concatenate([e.loop_s for e in eps])))
        p99 = [e.p99 for e in eps]
        reached = sum(e.reached_at is not None for e in eps)
        out.append(
            [
                robot, _label(row.command), str(row.H), str(len(eps)),
                f"{1 / loop:.0f} ({1e3 * loop:.2f})", f"{1e3 * np.median(p99):.2f} / {1e3 * max(p99):.2f}",
                str(sum(e.any_collision for e in eps)), f"{100 * sum(e.collided_steps for e in eps) / steps:.3f}",
                f"{reached} / {len(eps)}", str(sum(e.fallbacks for e in eps)), str(sum(e.deadline_hits for e in eps)),
                f"{PAPER[row.H][2]:.0f}", str(TARGET_HZ[row.H]),
            ]
        )  # fmt: skip
    return out


def _peer(robot: str, log: Path) -> list[str]:
    try:
        rows = [json.loads(line) for line in Path(log).read_text().splitlines() if line.strip()]
        ms = [np.asarray(r["step_ms"], np.float64) for r in rows]
        collided = [bool(r["collided"]) for r in rows]
        coll_steps = sum(int(r["collided_steps"]) for r in rows)
        steps = sum(int(r["steps"]) for r in rows)
        reached = sum(bool(r["reached"]) for r in rows)
        fallbacks = sum(int(r["fallbacks"]) for r in rows)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise FileFormatError(f"{log}: not an oink-peer run log ({exc!r})") from exc
    if not rows:
        raise FileFormatError(f"{log}: no runs logged")
    mean = float(np.mean(np.concatenate(ms)))
    p99 = [float(np.percentile(m, 99)) for m in ms]
    return [
        robot, PEER_NAME, "1", str(len(rows)), f"{1e3 / mean:.0f} ({mean:.2f})",
        f"{np.median(p99):.2f} / {max(p99):.2f}", str(sum(collided)), f"{100 * coll_steps / steps:.3f}",
        f"{reached} / {len(rows)}", str(fallbacks), "-", f"{PAPER[1][2]:.0f}", str(TARGET_HZ[1]),
    ]  # fmt: skip


def _pairs(specs: list, what: str) -> list[tuple[str, str]]:
    out = []
    for spec in specs:
        robot, sep, path = str(spec).partition("=")
        if not sep or not robot or not path:
            raise InvalidInputError(f"--{what} takes ROBOT=LOG, got {spec!r}")
        out.append((robot, path))
    return out


def sweep_table(logs: list, peers: list, command: str) -> str:
    """``logs``, ``peers``: ``(robot, log path)`` pairs -> the table's Markdown."""
    robots = list(dict.fromkeys(r for r, _ in logs))
    body = []
    for robot in robots:
        body += _ours(robot, [p for r, p in logs if r == robot])
        body += [_peer(robot, Path(p)) for r, p in peers if r == robot]
    header = [
        "robot", "controller", "H", "runs", "CF Hz (mean step ms)", "step p99 ms (median run / worst run)",
        "runs with a collision", "CR % (steps)", "goal reached", "fallbacks", "deadline hits",
        "paper CF Hz (GPU)", "target Hz",
    ]  # fmt: skip
    lines = [
        "# Safe MPC: the H sweep, ours and the peer on the same runs",
        "",
        f"Command: `{command}`; {platform.machine()}, 2 cores, loaded "
        "(two to five jobs at a time: each row's CF and p99 are its job's). "
        "Runs drawn as "
        "experiments/mpc.py says (seed 0; the Panda and the UR5 in the `table_pick` cell, its 8 257 static "
        "points and a box crossing the arm's way as a depth camera sees it, ~1e4 points a step; planar2 the "
        "paper's square); each log's command is in its first line. The peer runs the same draw and sensor "
        "frames, judged by the same exact checker (experiments/oink_peer.py says how it sees the box).",
        "",
        *table_lines(header, body, str),
        "",
        "Logs: " + ", ".join(f"`{p}`" for _, p in logs + peers) + ".",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(prog="python -m cssdf.experiments.mpc_sweep", description=__doc__.split("\n\n")[0])
    ap.add_argument("--log", nargs="+", required=True, metavar="ROBOT=LOG", help="cssdf experiment mpc run logs")
    ap.add_argument("--peer", nargs="*", default=[], metavar="ROBOT=LOG", help="cssdf experiment oink-peer logs")
    ap.add_argument("--out", default="results/mpc_sweep.md")
    a = ap.parse_args(argv)
    command = "cssdf experiment mpc-sweep --log " + " ".join(a.log) + (" --peer " + " ".join(a.peer) if a.peer else "")
    command += f" --out {a.out}"
    text = sweep_table(_pairs(a.log, "log"), _pairs(a.peer, "peer"), command)
    atomic_write_text(Path(a.out), text)
    print(text)


if __name__ == "__main__":
    main()
