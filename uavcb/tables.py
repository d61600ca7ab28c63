"""Plain-text tables: the summaries studies and commands print on stdout."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = ["Column", "Row", "format_table"]

Row = dict[str, float | int | str]
"""One tidy row of a table, a figure's data or a CSV: column -> value."""


@dataclass(frozen=True)
class Column:
    """One column of a printed table: header, row key, scale applied, format spec."""

    header: str
    key: str
    scale: float = 1.0
    spec: str = ".4g"


def format_table(rows: Sequence[Mapping[str, object]], columns: Sequence[Column]) -> str:
    """Rows as a right-aligned plain-text table with a header line and a rule."""
    cells = [
        [
            format(value * column.scale, column.spec)
            if isinstance(value := row[column.key], float | int)
            else str(value)
            for column in columns
        ]
        for row in rows
    ]
    headers = [column.header for column in columns]
    widths = [max(len(text) for text in col) for col in zip(headers, *cells, strict=True)]
    lines = [
        "  ".join(text.rjust(width) for text, width in zip(line, widths, strict=True))
        for line in (headers, *cells)
    ]
    lines.insert(1, "  ".join("-" * width for width in widths))
    return "\n".join(lines)
