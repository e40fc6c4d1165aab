"""Result tables as plain data, and their cells, CSV and Markdown text."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np


class Table(NamedTuple):
    """A result table: rows of plain values (floats, strings, bools), CSV- and Markdown-ready."""

    name: str  # file stem
    title: str
    columns: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]
    notes: str = ""

    @classmethod
    def from_rows(
        cls, name: str, title: str, rows: Sequence[Mapping[str, Any]], notes: str = ""
    ) -> Table:
        """A table whose columns are the keys of its first row, in order."""
        return cls(name, title, tuple(rows[0]), tuple(rows), notes=notes)


def fmt(x: Any, digits: int = 3) -> str:
    """A number for a table cell (`inf`/`nan` spelled out)."""
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    if x is None:
        return ""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.{digits}g}"
    return f"{x:.{max(digits - 1, 1)}e}"


def table_csv(table: Table) -> str:
    """CSV text (header + rows; full-precision numbers, `inf`/`nan` as text)."""
    lines = [",".join(table.columns)]
    for row in table.rows:
        cells = []
        for c in table.columns:
            v = row.get(c, "")
            if isinstance(v, float | np.floating) and math.isfinite(v):
                cells.append(repr(float(v)))
            else:
                cell = fmt(v) if not isinstance(v, str) else v
                cells.append(f'"{cell}"' if "," in cell else cell)
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub Markdown table; `|` inside a cell (e.g. `|e|`) is escaped."""

    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), "|" + "---|" * len(header), *map(line, rows)])
