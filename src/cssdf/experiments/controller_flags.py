"""The SafeMPC keywords that ``cssdf experiment mpc`` and ``python -m cssdf.experiments.perturb`` take
as flags, and the MPC experiment's run flags, declared once (a light module: the CLI builds its parser
without importing the controller; a run log's header command is read back with the same flags)."""

from __future__ import annotations

OFF = "off"  # a flag's word for a keyword set to None (``--lookahead off``: SafeMPC(lookahead=None))


def seconds_or_off(text: str):
    """``--lookahead``'s argument: seconds, or ``off`` (kept as ``OFF``; ``controller_keywords`` makes it None)."""
    if text.strip().lower() == OFF:
        return OFF
    return float(text)


# SafeMPC keywords a command line may set, each a flag of its own name (dashes for underscores): its type and help
CONTROLLER_FLAGS = {
    "proximal": (float, "SafeMPC proximal: the weight keeping a plan near the last one (default 0)"),
    "anticipation": (float, "SafeMPC anticipation (s): the margin's growth while a term closes in (default 0.1)"),
    "slack_price": (
        float,
        "SafeMPC slack_price (per rad/s): the safety rows' slacks priced linearly (default: quadratically)",
    ),
    "max_iter": (int, "SafeMPC max_iter: the OSQP iterations a solve may take (default 4000)"),
    "lookahead": (
        seconds_or_off,
        "SafeMPC lookahead (s): candidate motions checked that far ahead against the clouds' estimated motion "
        "(default 2; 'off': none)",
    ),
    "moving_truncation": (
        str,
        "SafeMPC moving_truncation: 'coarse' asks a moving cloud from need, its closing speed measured out to "
        "max_distance on a coarse copy; 'cap' asks it out to max_distance; 'need' as the others (default coarse)",
    ),
    "deadline_s": (float, "SafeMPC deadline_s (s): a step's time budget (default 0.8 dt; smaller stands in for load)"),
    "stall_solver": (str, "SafeMPC stall_solver: 'clarabel' solves a QP where OSQP stopped short (default: none)"),
}


def flag_name(keyword: str) -> str:
    """A SafeMPC keyword's flag: ``slack_price`` -> ``--slack-price``."""
    return "--" + keyword.replace("_", "-")


def flag_text(keyword: str, value) -> str:
    """`` --flag value`` as a logged command writes it: floats by ``:g``, ints as they are (so they parse
    back as ints), None as ``off``."""
    if value is None:
        text = OFF
    else:
        text = f"{value:g}" if isinstance(value, float) else str(value)
    return f" {flag_name(keyword)} {text}"


def add_controller_flags(parser) -> None:
    """Each ``CONTROLLER_FLAGS`` keyword as its flag (``flag_name``) on an argparse parser
    (``controller_keywords`` reads them back)."""
    for name, (kind, help_text) in CONTROLLER_FLAGS.items():
        parser.add_argument(flag_name(name), dest=name, type=kind, help=help_text)


def controller_keywords(args) -> dict:
    """The SafeMPC keywords a parsed command line set (flags left out are absent: SafeMPC's defaults;
    ``off`` is None)."""
    given = {k: getattr(args, k) for k in CONTROLLER_FLAGS if getattr(args, k) is not None}
    return {k: None if v == OFF else v for k, v in given.items()}


def add_mpc_run_flags(parser) -> None:
    """``cssdf experiment mpc``'s flags that say which runs it draws and how its controller is set (its
    log's header command holds exactly these: experiments/mpc_tables.py ``command_line``)."""
    parser.add_argument("--robot", default="planar2", choices=["planar2", "panda", "ur5"])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--runs-long", type=int, default=None, help="runs for H = 50 and 100 (default: --runs)")
    parser.add_argument("--horizons", type=int, nargs="+", default=[1, 10, 50, 100])
    parser.add_argument("--seed", type=int, default=0)
    add_controller_flags(parser)
    parser.add_argument(
        "--only",
        type=int,
        nargs="+",
        metavar="RUN",
        default=None,
        help="run only these runs (0-based) of the draw, each with the sensor noise it has in the whole job",
    )
    parser.add_argument("--out", default="results")
