"""Markdown tables and number formatting for the report."""

from __future__ import annotations

from typing import Sequence

__all__ = ["markdown_table", "fmt", "seconds"]


def markdown_table(
    header: Sequence[str], rows: Sequence[Sequence[str]], align: str | None = None
) -> list[str]:
    """A Markdown table as lines.

    Parameters
    ----------
    header : sequence of str
        Column titles.
    rows : sequence of sequences of str
        Cells, already formatted.
    align : str, optional
        One letter per column, ``l`` (left) or ``r`` (right); default: the first column
        left, the others right.

    Returns
    -------
    list of str
    """
    n = len(header)
    align = align or "l" + "r" * (n - 1)
    if len(align) != n or any(len(r) != n for r in rows):
        raise ValueError("markdown_table: every row and the alignment need one entry per column")
    rule = "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|"
    return ["| " + " | ".join(header) + " |", rule] + ["| " + " | ".join(r) + " |" for r in rows]


def fmt(x, spec: str = ".3g", none: str = "n/a") -> str:
    """``format(x, spec)``, or ``none`` for ``None``.

    Parameters
    ----------
    x : float or None
        The value.
    spec : str
        Format specification.
    none : str
        Text for ``None``.

    Returns
    -------
    str
    """
    return none if x is None else format(x, spec)


def seconds(x: float) -> str:
    """A time in seconds for prose.

    Parameters
    ----------
    x : float
        Time, s.

    Returns
    -------
    str
    """
    return f"{x:.6g} s"
