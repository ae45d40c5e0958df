"""Markdown tables, one way for every writer: the benchmarks, the experiments and the build's report."""

from __future__ import annotations

from typing import Callable, Iterable, Sequence


def cell(v: object) -> str:
    """A float to 4 significant digits, anything else as ``str``."""
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def table_lines(
    header: Sequence[str], rows: Iterable[Sequence[object]], fmt: Callable[[object], str] = cell
) -> list[str]:
    """The header, its rule and one line per row, each cell through ``fmt``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    return "\n".join(table_lines(header, rows))
