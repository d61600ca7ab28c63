"""What every figure looks like: resolution, size, colours, line styles, tick values, legends."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

__all__ = [
    "DPI",
    "FIGSIZE_IN",
    "FORMATION_GREYS",
    "LINESTYLES",
    "PALETTE",
    "ROUND_TICKS",
    "colors_for",
    "legend_columns",
    "palette_for",
]

DPI = 150
"""Resolution of saved PNGs [dots per inch]."""

FIGSIZE_IN = (6.4, 4.6)
"""Size of a one-axes figure [in] (width, height)."""

ROUND_TICKS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0)
"""Tick values of logarithmic axes (those inside the data's range are shown)."""

PALETTE = (
    "#0072B2",
    "#E69F00",
    "#009E73",
    "#CC79A7",
    "#D55E00",
    "#56B4E9",
    "#000000",
    "#F0E442",
)
"""Okabe-Ito colour-blind-safe colours, in the order methods first appear in the rows."""

LINESTYLES = ("-", "--", "-.", ":")
"""Line styles, cycled once the palette's colours repeat."""

FORMATION_GREYS: dict[str, str] = {"LAA": "0.25", "RAA": "0.55", "stay": "0.75"}
"""The fixed baselines are drawn in these greys in every figure (by label)."""


def colors_for(methods: Sequence[str], given: Mapping[str, str] | None = None) -> dict[str, str]:
    """``given`` colours where named, else :data:`PALETTE` in order of first appearance."""
    return {
        method: (given or {}).get(method, PALETTE[index % len(PALETTE)])
        for index, method in enumerate(methods)
    }


def palette_for(methods: Sequence[str]) -> dict[str, str]:
    """:data:`PALETTE` colours by place in ``methods``: pass the result as ``colors=`` so that a
    method keeps its colour in every figure, whatever subset a figure draws."""
    return colors_for(methods)


def legend_columns(labels: Sequence[str], width_in: float, most: int = 3) -> int:
    """Legend columns (at most ``most``) whose labels fit ``width_in`` at 8.5 pt."""
    longest = max((len(label) for label in labels), default=1)
    per_column_in = 0.068 * longest + 0.55  # ~0.068 in per character plus the line sample
    return max(1, min(most, len(labels), int(width_in // per_column_in)))
