"""The log and table of ``cssdf experiment mpc`` (experiments/mpc.py).

A run log (``mpc_<robot>.jsonl``) starts with a header record naming the command that made it, then one
record per run as it ends. The table is written from the runs in memory at the end of a job, or from one
or more logs as they stand (``--table-from-log [LOG ...]``): a job stopped part-way keeps the runs it
finished, and the shipped table of a robot can put side by side rows that took separate jobs (the Panda's
long horizons run ~7 min a run on 2 cores), each row naming the log, and the command, it came from;
``LOG:H[,H...]`` takes only those horizons of a log. A horizon may come from several logs where they are
one job split by ``--only``: the same command but for ``--only`` and ``--out``, no run in two of them
(the Panda's H = 50 row: the 41 runs that were hard before, then the other 59).
"""

from __future__ import annotations

import json
import platform
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._io import atomic_write_text
from .._tables import table_lines
from ..control.config import GAMMA, MAX_DISTANCE_ABOVE
from ..control.simulate import Episode
from ..errors import FileFormatError
from .controller_flags import flag_text

HORIZONS = (1, 10, 50, 100)
PAPER = {1: (0.62, 3.000, 280.275), 10: (3.44, 2.001, 204.230), 50: (3.21, 2.001, 56.425), 100: (4.83, 2.001, 39.098)}


@dataclass(frozen=True)
class Row:
    """One horizon's runs, and where they came from (``log`` / ``command``: None for a job's own runs; a
    log made before logs had a header has no command)."""

    H: int
    episodes: list
    log: Path | None = None
    command: str | None = None
    more: tuple = ()  # further (log, command, run count) of the same job split by --only (module doc)
    runs: frozenset = frozenset()  # the run indices the logs hold


def job_of(command: str | None) -> str | None:
    """A logged command without its ``--only`` and ``--out``: the job (draw, horizons, controller) its runs
    belong to."""
    if command is None:
        return None
    return re.sub(r" --out \S+", "", re.sub(r" --only( \d+)+", "", command))


def _out_flag(out: Path) -> str:
    return f" --out {out}" if str(out) != "results" else ""


def command_line(
    robot: str,
    runs: int,
    seed: int,
    out: Path,
    runs_long: int | None = None,
    horizons: tuple = HORIZONS,
    controller: dict | None = None,
    only: tuple = (),
) -> str:
    """The ``cssdf experiment mpc`` command that runs these rows; ``controller``: the SafeMPC keywords it
    sets, each written as its flag (experiments/controller_flags.py)."""
    return (
        f"cssdf experiment mpc --robot {robot} --runs {runs}"
        + (f" --runs-long {runs_long}" if runs_long else "")
        + (" --horizons " + " ".join(map(str, horizons)) if tuple(horizons) != HORIZONS else "")
        + f" --seed {seed}"
        + "".join(flag_text(k, v) for k, v in sorted((controller or {}).items()))
        + (" --only " + " ".join(map(str, only)) if only else "")
        + _out_flag(out)
    )


def table_command(robot: str, out: Path, logs: tuple = ()) -> str:
    """The ``cssdf experiment mpc --table-from-log`` command that writes a table from ``logs``."""
    return (
        f"cssdf experiment mpc --robot {robot}" + _out_flag(out) + " --table-from-log" + "".join(f" {p}" for p in logs)
    )


def log_header(command: str) -> dict:
    return {"command": command}


def log_row(H: int, run: int, ep: Episode) -> dict:
    """One run as the log keeps it (``episode_from_log`` reads it back; the step time as its mean)."""
    row = {
        "H": H,
        "run": run,
        "steps": ep.steps,
        "collided": ep.collided_steps,
        "mci": ep.max_speed,
        "loop_ms": 1e3 * float(np.mean(ep.loop_s)),
        "reached_at": ep.reached_at,
        "fallbacks": ep.fallbacks,
        "p99_ms": 1e3 * ep.p99,
        "deadline_hits": ep.deadline_hits,
    }
    if ep.interior_point:  # only with SafeMPC stall_solver: the rows of every other job stay as they were
        row["interior_point"] = ep.interior_point
    return row


def episode_from_log(r: dict) -> Episode:
    """``log_row``'s twin: an Episode with what the table needs (every step at the mean step time, so the
    step-weighted mean over runs is the same)."""
    return Episode(
        steps=int(r["steps"]),
        collided_steps=int(r["collided"]),
        max_speed=float(r["mci"]),
        loop_s=[1e-3 * float(r["loop_ms"])] * int(r["steps"]),
        reached_at=r["reached_at"],
        fallbacks=int(r["fallbacks"]),
        interior_point=int(r.get("interior_point", 0)),
        deadline_hits=int(r.get("deadline_hits", 0)),
        p99_s=None if "p99_ms" not in r else 1e-3 * float(r["p99_ms"]),
    )  # logs before stall_solver have none


def logged_runs(log: Path, command: str) -> dict:
    """``{(H, run): Episode}`` of the runs ``log`` holds if its header is ``command`` (a killed job of the
    same command: resume), else ``{}`` (no log, another command's, or one that does not read: the job
    starts it afresh). A last line cut short by the kill is dropped, and rewritten without it."""
    try:
        lines = Path(log).read_text().splitlines()
        if not lines or json.loads(lines[0]).get("command") != command:
            return {}
    except (OSError, ValueError, AttributeError):
        return {}
    done, kept = {}, [lines[0]]
    for line in lines[1:]:
        try:
            r = json.loads(line)
            done[(int(r["H"]), int(r["run"]))] = episode_from_log(r)
            kept.append(line)
        except (ValueError, KeyError, TypeError):
            break  # cut short by the kill: this run runs again
    if len(kept) < len(lines):
        atomic_write_text(Path(log), "\n".join(kept) + "\n")
    return done


def log_selection(spec: str) -> tuple[Path, tuple[int, ...] | None]:
    """``"LOG"`` -> (LOG, None: every horizon it holds); ``"LOG:H[,H...]"`` -> (LOG, those horizons), for a
    log that holds a horizon another log gives the table."""
    path, sep, tail = str(spec).rpartition(":")
    if sep and path and all(h.strip().isdigit() for h in tail.split(",")):
        return Path(path), tuple(int(h) for h in tail.split(","))
    return Path(spec), None


def read_logs(logs: list) -> list[Row]:
    """``logs``: run logs, each ``LOG`` or ``LOG:H[,H...]`` (``log_selection``) -> one Row per horizon, in
    the order met. A horizon in two logs is an error (which runs would the row count?)."""
    rows: dict[int, Row] = {}
    for spec in logs:
        log, only = log_selection(spec)
        try:
            records = [json.loads(line) for line in Path(log).read_text().splitlines() if line.strip()]
            command = next((r["command"] for r in records if "command" in r), None)
            by_h: dict[int, list[Episode]] = {}
            runs_h: dict[int, set] = {}
            for r in records:
                if "command" not in r and (only is None or int(r["H"]) in only):
                    by_h.setdefault(int(r["H"]), []).append(episode_from_log(r))
                    runs_h.setdefault(int(r["H"]), set()).add(int(r.get("run", -1)))
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise FileFormatError(f"{log}: not a cssdf MPC experiment log ({exc!r})") from exc
        if only is not None and set(only) - set(by_h):
            raise FileFormatError(f"{log}: no runs logged for horizon {sorted(set(only) - set(by_h))[0]}")
        for H, eps in by_h.items():
            if H not in PAPER:
                raise FileFormatError(f"{log}: horizon {H} is not one of the table's {sorted(PAPER)}")
            runs = frozenset(runs_h[H])
            if H in rows:
                rows[H] = _joined(rows[H], Row(H, eps, Path(log), command, runs=runs))
                continue
            rows[H] = Row(H, eps, Path(log), command, runs=runs)
    if not rows:
        raise FileFormatError(f"no runs logged in {', '.join(map(str, logs))}")
    return list(rows.values())


def _joined(row: Row, other: Row) -> Row:
    """Two logs' runs at one horizon as one row, where they are one job split by ``--only`` (module doc)."""
    same_job = row.command is not None and job_of(row.command) == job_of(other.command)
    if not same_job or (row.runs & other.runs) or -1 in row.runs | other.runs:
        raise FileFormatError(
            f"horizon {row.H} is logged in both {row.log} and {other.log}, not as one job split by --only "
            "(the same command but for --only and --out, no run in both): give each horizon one job"
        )
    return Row(
        row.H,
        row.episodes + other.episodes,
        row.log,
        row.command,
        row.more + ((other.log, other.command, len(other.episodes)),),
        row.runs | other.runs,
    )


def _cell(row: Row) -> list[str]:
    eps = row.episodes
    steps = sum(e.steps for e in eps)
    coll = sum(e.collided_steps for e in eps)
    loop = float(np.mean(np.concatenate([e.loop_s for e in eps])))
    reached = [e.reached_at for e in eps if e.reached_at is not None]
    pc = PAPER[row.H]
    p99 = [e.p99 for e in eps]
    return [
        str(row.H),
        str(len(eps)),
        f"{100 * coll / max(steps, 1):.3f}",
        str(sum(e.any_collision for e in eps)),
        f"{max(e.max_speed for e in eps):.3f}",
        f"{1 / loop:.0f} ({1e3 * loop:.2f})",
        f"{1e3 * np.median(p99):.2f} / {1e3 * max(p99):.2f}",
        f"{len(reached)} / {len(eps)} ({100 * len(reached) / len(eps):.0f} %)",
        f"{np.median(reached) if reached else float('nan'):.2f}",
        str(sum(e.fallbacks for e in eps)),
        str(sum(e.deadline_hits for e in eps)),
        f"{pc[0]} / {pc[1]} / {pc[2]}",
    ]


def write_table(
    robot: str, rows: list[Row], setting, dt: float, path: Path, command: str, tau: float = GAMMA + MAX_DISTANCE_ABOVE
) -> Path:
    """``setting``: experiments/mpc.py ``Setting`` (what the header says of the cloud); ``command``: the
    command that writes this table. Rows read from logs say which log (and command) each came from."""
    st = setting
    n_static = len(st.static_points)
    L = [
        f"# Safe MPC among a moving obstacle: {robot}",
        "",
        f"Command: `{command}`; {platform.machine()}, 2 cores, dt = {dt} s, "
        f"gamma {GAMMA} rad, cloud refreshed every step ({n_static} static points + the obstacle's"
        + ("; the two as separate clouds, a barrier each" if st.separate and n_static else "")
        + (f", voxel-downsampled by the controller to {st.voxel} m" if st.voxel else "")
        + (
            f", the space the camera's returns hide filled within {st.sensor.shadow} m of them "
            f"({st.sensor.fill_step} m grid)"
            if st.sensor.fills_shadow
            else ""
        )
        + f"; each term asked at its truncation from need, at most {tau:.3f} rad). Runs drawn as experiments/mpc.py"
        " says.",
        "",
    ]
    L += table_lines(
        [
            "H",
            "runs",
            "CR % (steps)",
            "runs with a collision",
            "MCI rad/s",
            "CF Hz (mean step ms)",
            "step p99 ms (median run / worst run)",
            "goal reached",
            "time to goal s (median)",
            "fallbacks",
            "deadline hits",
            "paper CR % / MCI / CF Hz",
        ],
        [_cell(r) for r in rows],
        str,
    )
    sourced = [r for r in rows if r.log is not None]
    if sourced:
        L += ["", "Rows from the run logs as they stand (a row's CF is that job's, on the machine of its day):"]
        for r in sourced:
            first = len(r.episodes) - sum(m[2] for m in r.more)
            L.append(
                f"- H = {r.H}: {first} runs from `{r.log}`"
                + (
                    f", made by `{r.command}`"
                    if r.command
                    else f", a log without its command (`{r.log.with_suffix('.md').name}` beside it names it)"
                )
                + "".join(f"; {count} runs from `{log}`, made by `{cmd}`" for log, cmd, count in r.more)
            )
    atomic_write_text(path, "\n".join(L) + "\n")
    return path
