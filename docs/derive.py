"""Figures that docs/reproduction.md quotes but no study writes as a column, derived from the
committed CSVs: ``python docs/derive.py [results]``.

* optimality gap (quick and paper): per method, its reward minus stay's per task (mean, range,
  tasks strictly above and within the versus-stay tie tolerance), and how NSGA-II's fronts
  compare with each decision (dominated, rate gain at equal energy, energy at equal rate);
* the paper ablation's Fig. 8: the closest pair of each formation.
"""

from __future__ import annotations

import csv
import itertools
import math
import sys
from pathlib import Path

TIE_TOLERANCE = 1e-3
"""Reward per agent within which a method counts as reaching stay's (versus-stay's default)."""


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


def versus_stay_per_task(tasks_csv: Path) -> None:
    """Each method's reward minus stay's on every task of an optimality-gap study."""
    rows = _rows(tasks_csv)
    stay = {row["task"]: float(row["reward"]) for row in rows if row["method"] == "stay"}
    for method in dict.fromkeys(row["method"] for row in rows):
        gaps = [float(r["reward"]) - stay[r["task"]] for r in rows if r["method"] == method]
        above = sum(gap > 0 for gap in gaps)
        tied = sum(gap >= -TIE_TOLERANCE for gap in gaps)
        print(
            f"  {method}: mean {sum(gaps) / len(gaps):+.4f}, range {min(gaps):+.4f} to "
            f"{max(gaps):+.4f}; above stay on {above}/{len(gaps)}, within {TIE_TOLERANCE:g} "
            f"or above on {tied}/{len(gaps)}"
        )


def pareto_comparison(pareto_csv: Path) -> None:
    """Each decision against its task's NSGA-II front."""
    for row in _rows(pareto_csv):
        if row["kind"] != "method" or not row["front_rate_bps"]:
            continue
        gain = 100 * (float(row["front_rate_bps"]) / float(row["rate_bps"]) - 1)
        print(
            f"  task {row['task']} {row['method']}: dominated {row['dominated']}, front rate "
            f"{gain:+.1f} % at equal energy, {float(row['total_energy_j']):.0f} J -> "
            f"{float(row['front_energy_j']):.0f} J at equal rate"
        )


def closest_pairs(formation_csv: Path) -> None:
    """The smallest distance between two UAVs of each drawn formation [m]."""
    rows = _rows(formation_csv)
    for (method, stage), group in itertools.groupby(rows, key=lambda r: (r["method"], r["stage"])):
        points = [(float(r["x_m"]), float(r["y_m"]), float(r["z_m"])) for r in group]
        closest = min(math.dist(a, b) for a, b in itertools.combinations(points, 2))
        print(f"  {method} / {stage}: closest pair {closest:.3f} m")


def main(results: Path) -> None:
    for preset in ("quick", "paper"):
        gap = results / preset / "optimality-gap"
        print(f"{gap}: reward minus stay's per task")
        versus_stay_per_task(gap / "optimality_gap_tasks.csv")
        print(f"{gap}: against the NSGA-II fronts")
        pareto_comparison(gap / "optimality_gap_pareto.csv")
    fig8 = results / "paper" / "ablation" / "fig8_formation_observation.csv"
    print(f"{fig8}:")
    closest_pairs(fig8)


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "results"))
