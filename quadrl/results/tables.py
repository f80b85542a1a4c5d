"""Markdown tables of the reports and benchmarks. Standard library only."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

ALIGN = {"left": "---", "right": "---:"}


def md_table(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], align: Sequence[str] | None = None
) -> str:
    """A GitHub markdown table; ``|`` and newlines inside a cell are escaped.

    Args:
        headers: column titles.
        rows: one sequence of cells per row (``str()`` of each).
        align: per column ``"left"`` or ``"right"`` (default: all left).

    Returns:
        The table's lines joined by newlines (no trailing newline).
    """
    align = ["left"] * len(headers) if align is None else list(align)
    if len(align) != len(headers) or any(a not in ALIGN for a in align):
        raise ValueError(f"align must give 'left' or 'right' per column, got {align!r}")

    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(map(cell, headers)) + " |"]
    lines.append("|" + "".join(ALIGN[a] + "|" for a in align))
    lines += ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
    return "\n".join(lines)


def key_value_table(items: Mapping[str, Any], headers: Sequence[str] = ("item", "value")) -> str:
    """Two-column table of a mapping (the machine table, the wall time per phase)."""
    return md_table(headers, [[k, v] for k, v in items.items()])
