"""Paper Table III (``table:optimization_results``): the two-BS mission, every method.

Per trained run, :func:`uavcb.evaluate.evaluate_run` flies the calibrated two-BS mission
(:data:`uavcb.env.missions.PAPER_MISSION`): the swarm beamforms to the far BS 1 from a seeded
start, then flies from that formation to serve the nearer BS 2. Per BS we report the rate
[bit/s] and the flight energy of the swarm [J] — mean over seeds with a 95 % bootstrap interval
(and the IQM in the CSV) — for the five learners, beside LAA and RAA
(:func:`uavcb.evaluate.evaluate_formation`, deterministic: one value) and beside the paper's
numbers (:data:`PAPER_TABLE3`). The flight paths of the mission (the paper's Appendix B) are
drawn in 3-D for each method (the first seed's run of each learner).

Outputs: ``table3.csv`` (tidy: method, BS, quantity, statistics, paper value), ``table3.md``
(the paper's layout, ours with its interval beside the paper's), ``table3_intervals.png/.csv``
and ``table3_flight_paths.png/.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from uavcb.env.core import Observation, UVAAEnv
from uavcb.env.missions import PAPER_MISSION, Mission, run_mission
from uavcb.evaluate import evaluate_formation, evaluate_run, formation_policy, mission_report
from uavcb.experiments.aggregate import Row, interval_row
from uavcb.experiments.convergence import LEARNERS
from uavcb.experiments.sweep import Variant
from uavcb.plots import (
    palette_for,
    plot_flight_paths_3d,
    plot_interval_estimates,
    save_table_csv,
    save_table_markdown,
)
from uavcb.scenario import Scenario
from uavcb.train import load_config, load_learner, make_env

__all__ = [
    "FORMATIONS",
    "PAPER_TABLE3",
    "VARIANTS",
    "MissionTrace",
    "formation_trace",
    "learner_trace",
    "outputs",
    "scenario_of",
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

FORMATIONS: tuple[tuple[str, str], ...] = (("laa", "LAA"), ("raa", "RAA"))
"""Geometric baselines (formation name, label), as the paper's table."""

VARIANTS: tuple[Variant, ...] = LEARNERS
"""The learners' runs (the same cells as Fig. 5 and 6)."""

_FORMATION_GREYS = ("0.25", "0.55")

_QUANTITIES = (("rate_bps", "rate (bit/s)"), ("energy_j", "energy (J)"))

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------- mission traces
@dataclass(frozen=True)
class MissionTrace:
    """Where the swarm was at each stage of a mission, and the per-leg report."""

    stages: tuple[str, ...]
    """``start``, then one stage per BS."""
    positions_m: Array
    """``[K + 1, N, 3]`` positions [m] at the start and after each leg."""
    weights: Array
    """``[K + 1, N]`` excitation weights."""
    legs: list[dict[str, float]]
    """:func:`uavcb.evaluate.mission_report` of the mission."""


def _trace(env: UVAAEnv, act: Callable[[Observation], Tensor], mission: Mission) -> MissionTrace:
    start, weights = mission.start(env)
    with torch.no_grad():
        infos = run_mission(env, act, mission)
    positions = [start, *(info["positions"][0] for info in infos)]
    excitations = [weights, *(info["weights"][0] for info in infos)]
    return MissionTrace(
        stages=("start", *(f"BS {leg + 1} formation" for leg in range(len(infos)))),
        positions_m=torch.stack(positions).double().cpu().numpy(),
        weights=torch.stack(excitations).double().cpu().numpy(),
        legs=mission_report(infos),
    )


def learner_trace(run_dir: str | Path, mission: Mission = PAPER_MISSION) -> MissionTrace:
    """The mission flown by a trained run's deterministic policy (as ``evaluate_run``)."""
    config, learner = load_learner(Path(run_dir))
    env = make_env(config, 1, seed=config.eval_seed)

    def act(observation: Observation) -> Tensor:
        return learner.act(observation.obs, observation.state, deterministic=True).actions

    return _trace(env, act, mission)


def formation_trace(
    name: str, scenario: Scenario, mission: Mission = PAPER_MISSION
) -> MissionTrace:
    """The mission flown by a geometric formation (as ``evaluate_formation``)."""
    env = UVAAEnv(scenario, dtype=torch.float64)
    return _trace(env, formation_policy(env, name), mission)


def scenario_of(runs: Mapping[str, Sequence[Path]]) -> Scenario:
    """The scenario of the first run (all runs of a reproduction share it); the default else."""
    for run_dirs in runs.values():
        for run_dir in run_dirs:
            return load_config(Path(run_dir) / "config.yaml").scenario
    return Scenario()


# ----------------------------------------------------------------------------- the table
def table_rows(
    legs_by_method: Mapping[str, Sequence[Sequence[Mapping[str, float]]]],
) -> list[Row]:
    """Tidy Table III rows: per method, BS and quantity the statistics over seeds.

    Args:
        legs_by_method: method label -> one mission report (list of legs) per seed.

    Returns:
        Rows ``method, bs, quantity`` + :func:`~uavcb.experiments.aggregate.interval_row`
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
                    interval_row(
                        values,
                        method=method,
                        bs=leg + 1,
                        quantity=quantity,
                        paper=paper[2 * leg + position] if leg < 2 else math.nan,
                    )
                )
    return rows


def _number(value: float, quantity: str) -> str:
    if not math.isfinite(value):
        return "/"
    if quantity == "energy_j":
        return f"{value:.0f}"
    exponent = math.floor(math.log10(abs(value))) if value else 0
    return f"{value / 10**exponent:.3f}e{exponent}"


def _markdown_rows(rows: Sequence[Row]) -> tuple[list[dict[str, str]], list[tuple[str, str]]]:
    legs = sorted({int(row["bs"]) for row in rows})
    columns = [("Method", "method")]
    for leg in legs:
        for quantity, header in _QUANTITIES:
            columns.append((f"BS {leg} {header}, ours", f"{leg}{quantity}"))
            columns.append(("paper", f"{leg}{quantity}paper"))
    table: dict[str, dict[str, str]] = {}
    for row in rows:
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


def outputs(
    variants: Sequence[Variant], runs: Mapping[str, Sequence[Path]], out_dir: Path
) -> list[Path]:
    """Evaluate every run on the mission; write the table, its figure and the flight paths."""
    scenario = scenario_of(runs)
    mission = PAPER_MISSION
    legs: dict[str, list[list[dict[str, float]]]] = {
        label: [evaluate_formation(name, scenario, mission)] for name, label in FORMATIONS
    }
    traces = {label: formation_trace(name, scenario, mission) for name, label in FORMATIONS}
    for variant in variants:
        run_dirs = runs.get(variant.key, ())
        legs[variant.label] = [evaluate_run(run_dir)["legs"] for run_dir in run_dirs]
        if run_dirs:
            traces[variant.label] = learner_trace(run_dirs[0], mission)
    rows = table_rows(legs)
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
        for row in rows
    ]
    written.extend(
        plot_interval_estimates(
            interval,
            out_dir / "table3_intervals.png",
            title="Two-BS mission (paper Table III): mean over seeds, 95 % bootstrap CI",
            reference_label="paper Table III",
            colors={
                **palette_for([variant.label for variant in variants]),
                **dict(zip((label for _, label in FORMATIONS), _FORMATION_GREYS, strict=True)),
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
        for method, trace in traces.items()
        for stage in range(len(trace.stages))
        for uav in range(trace.positions_m.shape[1])
    ]
    first = next(iter(traces.values()))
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
