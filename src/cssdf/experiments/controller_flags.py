"""The SafeMPC keywords that ``cssdf experiment mpc`` and ``python -m cssdf.experiments.perturb`` take
as flags, declared once (a light module: the CLI builds its parser without importing the controller)."""

from __future__ import annotations

# SafeMPC keywords a command line may set, each a float flag of its own name, and the help each flag gives
CONTROLLER_FLAGS = {"proximal": "SafeMPC proximal: the weight keeping a plan near the last one (default 0)",
                    "anticipation": "SafeMPC anticipation (s): the margin's growth while a term closes in (default 0.1)",
                    "slack_price": "SafeMPC slack_price (per rad/s): the safety rows' slacks priced linearly (default: quadratically)"}


def add_controller_flags(parser) -> None:
    """``--proximal`` / ``--anticipation`` / ``--slack-price`` on an argparse parser (``controller_keywords`` reads them back)."""
    for name, help_text in CONTROLLER_FLAGS.items():
        parser.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, help=help_text)


def controller_keywords(args) -> dict:
    """The SafeMPC keywords a parsed command line set (flags left out are absent: SafeMPC's defaults)."""
    return {k: getattr(args, k) for k in CONTROLLER_FLAGS if getattr(args, k) is not None}
