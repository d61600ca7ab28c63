"""Paper Table III (``table:optimization_results``): the two-BS mission, every method.

Per trained run, :func:`uavcb.evaluate.evaluate_run` flies the calibrated two-BS mission
(:data:`uavcb.env.missions.PAPER_MISSION`): the swarm beamforms to the far BS 1 from a seeded
start, then flies from that formation to serve the nearer BS 2. Per BS we report the rate
[bit/s] and the flight energy of the swarm [J] — mean over seeds with a 95 % bootstrap interval
(and the IQM in the CSV) — for the five learners and ours, beside the fixed baselines LAA, RAA
and stay (deterministic: one value) and beside the paper's numbers (:data:`PAPER_TABLE3`). Every
decision is flown through the C5 safety layer (:mod:`uavcb.env.safety`); the CSV also gives per
BS the violating pairs of the decision and of the flown formation and the energy the layer
added (:data:`SAFETY_QUANTITIES`). The flight paths of the mission (the paper's Appendix B) are
drawn in 3-D for each method (the first seed's run of each learner).

Outputs: ``table3.csv`` (tidy: method, BS, quantity, statistics, paper value), ``table3.md``
(the paper's layout, ours with its interval beside the paper's), ``table3_intervals.png/.csv``
and ``table3_flight_paths.png/.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from uavcb.env.missions import PAPER_MISSION, Mission
from uavcb.evaluate import MissionTrace, mission_policy, mission_trace
from uavcb.experiments.grid import Grid, GridConfig, Variant, algorithm_variants
from uavcb.experiments.learning import LEARNING_PRESETS
from uavcb.experiments.stats import summary_row
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.plotting import (
    FORMATION_GREYS,
    Rows,
    palette_for,
    plot_interval_estimates,
    save_table_csv,
)
from uavcb.plotting.formations import plot_flight_paths_3d
from uavcb.registry import COMPARED_LEARNERS, label_of
from uavcb.runs import FIXED_POLICIES, load_policy
from uavcb.scenario import Scenario
from uavcb.tables import Column, Row, format_table

__all__ = [
    "PAPER_TABLE3",
    "TABLE3",
    "VARIANTS",
    "Table3Result",
    "evaluate_missions",
    "table_rows",
]

PAPER_TABLE3: dict[str, tuple[float, float, float, float]] = {
    "LAA": (1.020e6, 15208.0, 1.793e7, math.nan),
    "RAA": (0.998e6, 14217.0, 1.788e7, math.nan),
    "MADDPG": (1.027e6, 22319.0, 1.904e7, 17913.0),
    "IPPO": (1.022e6, 15790.0, 1.867e7, 21110.0),
    "MAPPO": (1.035e6, 15025.0, 1.896e7, 23252.0),
    "HATRPO": (1.032e6, 13765.0, 1.838e7, 11779.0),
    "HATRPO-UCB": (1.029e6, 13401.0, 1.825e7, 10261.0),
}
"""Liu et al., "UAV-enabled Collaborative Beamforming via Multi-Agent Deep Reinforcement
Learning", IEEE TMC, Table III: (BS 1 rate [bit/s], BS 1 energy [J], BS 2 rate [bit/s],
BS 2 energy [J]) per method; NaN where the paper prints "/" (the formation stays)."""


VARIANTS: tuple[Variant, ...] = algorithm_variants(COMPARED_LEARNERS)
"""The learners' runs (the same cells as Fig. 5 and 6)."""


_QUANTITIES = (("rate_bps", "rate (bit/s)"), ("energy_j", "energy (J)"))
SAFETY_QUANTITIES: tuple[str, ...] = ("violated_pairs_decided", "violated_pairs", "safety_energy_j")
"""Mission-report entries of the safety layer in ``table3.csv`` (no paper value)."""

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------- the table
def table_rows(
    legs_by_method: Mapping[str, Sequence[Sequence[Mapping[str, float]]]],
) -> list[Row]:
    """Tidy Table III rows: per method, BS and quantity the statistics over seeds.

    Args:
        legs_by_method: method label -> one mission report (list of legs) per seed.

    Returns:
        Rows ``method, bs, quantity`` + :func:`~uavcb.experiments.stats.summary_row`
        columns + ``paper`` (NaN where the paper gives none).
    """
    rows: list[Row] = []
    for method, reports in legs_by_method.items():
        if not reports:
            continue
        paper = PAPER_TABLE3.get(method, (math.nan,) * 4)
        for leg in range(len(reports[0])):
            for position, (quantity, _) in enumerate(_QUANTITIES):
                values = [report[leg][quantity] for report in reports]
                rows.append(
                    summary_row(
                        values,
                        method=method,
                        bs=leg + 1,
                        quantity=quantity,
                        paper=paper[2 * leg + position] if leg < 2 else math.nan,
                    )
                )
            rows.extend(
                summary_row(
                    [report[leg][quantity] for report in reports],
                    method=method,
                    bs=leg + 1,
                    quantity=quantity,
                    paper=math.nan,
                )
                for quantity in SAFETY_QUANTITIES
            )
    return rows


def _number(value: float, quantity: str) -> str:
    if not math.isfinite(value):
        return "/"
    if quantity == "energy_j":
        return f"{value:.0f}"
    exponent = math.floor(math.log10(abs(value))) if value else 0
    return f"{value / 10**exponent:.3f}e{exponent}"


def _paper_rows(rows: Sequence[Row]) -> list[Row]:
    """The rows of the paper's quantities (rate and energy)."""
    return [row for row in rows if row["quantity"] in dict(_QUANTITIES)]


def _markdown_rows(rows: Sequence[Row]) -> tuple[list[Row], list[tuple[str, str]]]:
    legs = sorted({int(row["bs"]) for row in rows})
    columns = [("Method", "method")]
    for leg in legs:
        for quantity, header in _QUANTITIES:
            columns.append((f"BS {leg} {header}, ours", f"{leg}{quantity}"))
            columns.append(("paper", f"{leg}{quantity}paper"))
    table: dict[str, Row] = {}
    for row in _paper_rows(rows):
        line = table.setdefault(str(row["method"]), {"method": str(row["method"])})
        quantity = str(row["quantity"])
        ours = _number(float(row["mean"]), quantity)
        if int(row["n_seeds"]) > 1:
            low = _number(float(row["ci_low"]), quantity)
            high = _number(float(row["ci_high"]), quantity)
            ours += f" [{low}, {high}]"
        line[f"{row['bs']}{quantity}"] = ours
        line[f"{row['bs']}{quantity}paper"] = _number(float(row["paper"]), quantity)
    return list(table.values()), columns


@dataclass(frozen=True)
class Table3Result:
    """Every run and formation flown on the mission."""

    rows: list[Row]
    """:func:`table_rows` of every method."""
    traces: dict[str, MissionTrace]
    """Method label -> the mission of its first seed (formations: the formation)."""
    scenario: Scenario
    """The runs' scenario."""
    variants: tuple[Variant, ...]
    """The learners' grid (colours)."""
    mission: Mission
    """The mission flown."""


def evaluate_missions(runs: TrainedRuns) -> Table3Result:
    """Fly the fixed baselines (LAA, RAA, stay) and every run (each seed) on the paper's
    mission, deployed (C5 safety layer on)."""
    scenario, variants, finished = runs.scenario, runs.grid.variants, runs.finished
    mission = PAPER_MISSION
    traces = {
        label_of(name): mission_trace(mission_policy(name, scenario), mission)
        for name in FIXED_POLICIES
    }
    legs: dict[str, list[list[dict[str, float]]]] = {
        label: [trace.legs] for label, trace in traces.items()
    }
    for variant in variants:
        flown = [
            mission_trace(load_policy(run_dir), mission)
            for run_dir in finished.get(variant.key, ())
        ]
        legs[variant.label] = [trace.legs for trace in flown]
        if flown:
            traces[variant.label] = flown[0]
    return Table3Result(table_rows(legs), traces, scenario, tuple(variants), mission)


class Table3(Study[GridConfig, Table3Result]):
    """Paper Table III (module docstring)."""

    def grid(self, config: GridConfig) -> Grid:
        return Grid.of(VARIANTS, config)

    def compute(self, config: GridConfig, runs: TrainedRuns, context: StudyContext) -> Table3Result:
        return evaluate_missions(runs)

    def write(self, result: Table3Result, out_dir: Path) -> list[Path]:
        """The table (CSV, Markdown), its interval figure and the flight paths."""
        rows, mission, scenario = result.rows, result.mission, result.scenario
        written = [save_table_csv(rows, out_dir / "table3.csv")]
        markdown, columns = _markdown_rows(rows)
        written.append(save_table_markdown(markdown, out_dir / "table3.md", columns))
        interval = [
            {
                "panel": f"BS {row['bs']} {dict(_QUANTITIES)[str(row['quantity'])]}",
                "method": row["method"],
                "estimate": row["mean"],
                "ci_low": row["ci_low"],
                "ci_high": row["ci_high"],
                "n_seeds": row["n_seeds"],
                "reference": row["paper"],
            }
            for row in _paper_rows(rows)
        ]
        written.extend(
            plot_interval_estimates(
                interval,
                out_dir / "table3_intervals.png",
                title="Two-BS mission (paper Table III): mean over seeds, 95 % bootstrap CI",
                reference_label="paper Table III",
                colors={
                    **palette_for([variant.label for variant in result.variants]),
                    **FORMATION_GREYS,
                },
            )
        )
        path_rows: list[Row] = [
            {
                "method": method,
                "uav": uav,
                "stage": trace.stages[stage],
                "x_m": float(trace.positions_m[stage, uav, 0]),
                "y_m": float(trace.positions_m[stage, uav, 1]),
                "z_m": float(trace.positions_m[stage, uav, 2]),
                "weight": float(trace.weights[stage, uav]),
            }
            for method, trace in result.traces.items()
            for stage in range(len(trace.stages))
            for uav in range(trace.positions_m.shape[1])
        ]
        first = next(iter(result.traces.values()))
        written.extend(
            plot_flight_paths_3d(
                path_rows,
                out_dir / "table3_flight_paths.png",
                stages=first.stages,
                bs_xy_m=[(bs[0], bs[1]) for bs in mission.bs_positions_m],
                z_range_m=(scenario.h_min_m, scenario.h_max_m),
                title="Flight paths of the two-BS mission (first seed): horizontal, then vertical; "
                "arrows point to BS 1 and BS 2",
            )
        )
        return written

    def table(self, result: Table3Result) -> str:
        markdown, columns = _markdown_rows(result.rows)
        safety = {
            (str(row["method"]), int(row["bs"]), str(row["quantity"])): float(row["mean"])
            for row in result.rows
            if row["quantity"] in SAFETY_QUANTITIES
        }
        notes = [
            f"{method} BS {bs}: {safety[method, bs, 'violated_pairs_decided']:.2g} -> "
            f"{safety[method, bs, 'violated_pairs']:.2g} pairs, "
            f"{safety[method, bs, 'safety_energy_j']:+.3g} J"
            for method, bs, quantity in safety
            if quantity == "violated_pairs_decided"
        ]
        return (
            "Two-BS mission (paper Table III), mean over seeds [95 % CI]:\n"
            + format_table(markdown, [Column(header, key) for header, key in columns])
            + "\nC5 safety layer (violating pairs decided -> flown, energy added): "
            + "; ".join(notes)
        )


TABLE3 = Table3(
    name="table3",
    description="paper Table III: two-BS mission rate and energy, LAA/RAA, flight paths",
    presets=LEARNING_PRESETS,
)
"""Paper Table III."""


# ----------------------------------------------------------------------------- Markdown


def save_table_markdown(
    rows: Rows, path: str | Path, columns: Sequence[tuple[str, str]] | None = None
) -> Path:
    """Write ``rows`` as a GitHub-flavoured markdown table.

    Args:
        rows: the table rows; values are written with ``str`` (format them before).
        path: the ``.md`` file (parent folders are created).
        columns: ``(header, key)`` pairs; default every key, in first-seen order.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if columns is None:
        columns = [(name, name) for name in dict.fromkeys(n for row in rows for n in row)]
    lines = [
        "| " + " | ".join(header for header, _ in columns) + " |",
        "|" + "|".join("---" for _ in columns) + "|",
        *("| " + " | ".join(str(row.get(key, "")) for _, key in columns) + " |" for row in rows),
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
