"""``uavcb reference``: a per-task reference for any scenario from the command line (issue 26:
only num_uavs could be set, and a run of another scenario was scored in the paper's)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import pytest

from uavcb.cli import main

SCENARIO = [
    "scenario.num_uavs=3",
    "scenario.channel.carrier_frequency_hz=915e6",
    "scenario.bs_distance_range_m=[3000,3000]",
    "scenario.position_error_std_m=0.05",
    "tasks=2",
]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_reference_of_a_custom_scenario_side_by_side(tmp_path: Path) -> None:
    out = tmp_path / "ref"
    code, printed, err = _run(
        ["reference", "--preset", "tiny", "--no-progress", "--out", str(out), *SCENARIO]
    )
    assert code == 0, err
    assert "N = 3, 9.15e+08 Hz" in printed and "hover error 0.05 m (open loop)" in printed
    with (out / "reference.csv").open() as handle:
        rows = {row["method"]: row for row in csv.DictReader(handle)}
    assert list(rows) == ["stay", "LAA", "RAA", "global", "global (robust)"]
    assert float(rows["global (robust)"]["reward_pct"]) == pytest.approx(100.0)
    assert float(rows["stay"]["vs_stay"]) == 0.0
    # the robust search starts from stay and from the error-free reference: never below either
    robust = float(rows["global (robust)"]["reward"])
    assert robust >= float(rows["stay"]["reward"]) - 1e-9
    assert robust >= float(rows["global"]["reward"]) - 1e-9
    with (out / "reference_tasks.csv").open() as handle:
        assert sum(1 for _ in csv.DictReader(handle)) == 5 * 2
    config = json.loads((out / "reference_config.json").read_text())
    assert config["scenario"]["channel"]["carrier_frequency_hz"] == 915e6

    before = (out / "reference.csv").read_bytes()
    code, _, err = _run(["reference", "--preset", "tiny", "--out", str(out), *SCENARIO])
    assert code == 2 and "--force" in err  # never overwritten silently
    assert (out / "reference.csv").read_bytes() == before


def test_reference_keys_are_discoverable() -> None:
    code, printed, _ = _run(["reference", "--preset", "tiny", "--show-config", *SCENARIO])
    assert code == 0
    assert "scenario.channel.carrier_frequency_hz = 915000000.0" in printed
    code, _, err = _run(["reference", "scenario.carrier_frequency_hz=915e6"])
    assert code == 2 and "did you mean scenario.channel.carrier_frequency_hz" in err
    code, _, err = _run(["reference", "no/such/run"])
    assert code == 2 and "not a run directory" in err
