"""The leaderboard: every method on every committed task set, one protocol each, from the
committed study results (no number is typed here).

``python docs/leaderboard.py`` writes ``results/leaderboard.csv``; the docs build
(``docs/generate.py``) writes the page ``_generated/leaderboard.md`` from the same rows, and
``tests/test_docs.py`` checks that the committed CSV is current. Per budget (``quick``, ``paper``)
three task sets, each with its protocol:

* ``evaluation set``: the runs' fixed 256 evaluation tasks (``eval_seed`` 12345), deterministic
  actions flown through the C5 safety layer, mean over seeds and tasks (``versus-stay``);
* ``optimality-gap tasks``: the 12 (quick) or 32 (paper) tasks of seed 31415, error-free,
  decisions after the safety layer, seed-0 runs, against the local and the global reference
  (``optimality-gap``);
* ``optimality-gap tasks, 2 cm hover error``: the first 12 / 32 of those tasks, the expected
  reward under a 2 cm closed-loop hover error, against the robust global reference
  (``versus-stay``).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
OUT = RESULTS / "leaderboard.csv"

COLUMNS = (
    "budget",
    "task_set",
    "protocol",
    "method",
    "kind",
    "reward",
    "reward_ci_low",
    "reward_ci_high",
    "pct_of_reference",
    "reference",
    "violated_pairs",
    "source",
)
"""The leaderboard's columns (reward per agent; the percentage of the task set's best
reference; violating pairs after the safety layer; the committed CSV each row comes from)."""

PROTOCOLS = {
    "evaluation set": "256 evaluation tasks (eval_seed 12345), deterministic, C5 safety layer "
    "on, mean over seeds and tasks",
    "optimality-gap tasks": "seed-31415 tasks, error-free, decisions after the safety layer, "
    "seed-0 runs",
    "optimality-gap tasks, 2 cm hover error": "expected reward under a 2 cm closed-loop hover "
    "error (closed form), mean over seeds and tasks",
}
"""Task set -> how its numbers were obtained."""


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _relative(path: Path) -> str:
    return str(path.relative_to(ROOT))


def rows(results: Path = RESULTS) -> list[dict[str, str]]:
    """Every leaderboard row from the committed CSVs under ``results`` (a missing study of a
    budget is left out)."""
    table: list[dict[str, str]] = []
    for budget in ("quick", "paper"):
        versus = results / budget / "versus-stay" / "versus_stay.csv"
        gap = results / budget / "optimality-gap" / "optimality_gap_table.csv"
        if versus.is_file():
            for row in _read(versus):
                common = {"budget": budget, "method": row["method"], "kind": row["kind"]}
                common |= {"violated_pairs": row["violated_pairs"], "source": _relative(versus)}
                if row["kind"] != "optimiser":  # the robust reference decides on the gap tasks
                    table.append(
                        {
                            **common,
                            "task_set": "evaluation set",
                            "reward": row["reward"],
                            "reward_ci_low": row["reward_ci_low"],
                            "reward_ci_high": row["reward_ci_high"],
                            "pct_of_reference": "",
                            "reference": "",
                        }
                    )
                table.append(
                    {
                        **common,
                        "task_set": "optimality-gap tasks, 2 cm hover error",
                        "reward": row["expected_reward"],
                        "reward_ci_low": row["expected_reward_ci_low"],
                        "reward_ci_high": row["expected_reward_ci_high"],
                        "pct_of_reference": row["robust_pct"],
                        "reference": "global (robust)",
                    }
                )
        if gap.is_file():
            for row in _read(gap):
                table.append(
                    {
                        "budget": budget,
                        "task_set": "optimality-gap tasks",
                        "method": row["method"],
                        "kind": row["kind"],
                        "reward": row["reward_mean"],
                        "reward_ci_low": row["reward_ci_low"],
                        "reward_ci_high": row["reward_ci_high"],
                        "pct_of_reference": row["reward_pct_mean"],
                        "reference": "global",
                        "violated_pairs": row.get("violated_pairs_mean", ""),
                        "source": _relative(gap),
                    }
                )
    order = list(PROTOCOLS)
    table.sort(key=lambda row: (row["budget"] != "quick", order.index(row["task_set"])))
    return [{"protocol": PROTOCOLS[row["task_set"]], **row} for row in table]


def write_csv(path: Path = OUT) -> Path:
    """The leaderboard as ``results/leaderboard.csv``."""
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows({name: row[name] for name in COLUMNS} for row in rows())
    return path


def _number(value: str, spec: str) -> str:
    return "" if value in ("", "nan") else format(float(value), spec)


def page() -> str:
    """The docs page: one table per budget and task set, its protocol above it."""
    lines = [
        "# Leaderboard",
        "",
        "Every method on every committed task set, read from the committed study CSVs by",
        "`docs/leaderboard.py` (the same rows as `results/leaderboard.csv`). Reward per agent",
        "with its 95 % bootstrap interval; the percentage of the task set's best reference;",
        "violating pairs after the C5 safety layer.",
    ]
    table = rows()
    for budget in ("quick", "paper"):
        for task_set, protocol in PROTOCOLS.items():
            mine = [row for row in table if row["budget"] == budget and row["task_set"] == task_set]
            if not mine:
                continue
            lines += [
                "",
                f"## {budget}: {task_set}",
                "",
                f"{protocol}; from `{mine[0]['source']}`.",
                "",
            ]
            lines += [
                "| method | kind | reward | 95 % CI | % of reference | violating pairs |",
                "|---|---|---|---|---|---|",
            ]
            lines += [
                f"| {row['method']} | {row['kind']} | {_number(row['reward'], '.3f')} | "
                f"[{_number(row['reward_ci_low'], '.3f')}, "
                f"{_number(row['reward_ci_high'], '.3f')}] "
                f"| {_number(row['pct_of_reference'], '.2f')} | "
                f"{_number(row['violated_pairs'], '.2f')} |"
                for row in mine
            ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(write_csv(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT))
