"""`uavcb reproduce optimality-gap`: methods against per-task optimisers, end to end (tiny)."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from uavcb.cli import main
from uavcb.studies.optimality_gap import (
    OPTIMALITY_GAP,
    OPTIMALITY_GAP_PRESETS,
    OptimalityGapConfig,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cli_tiny_end_to_end(
    trained_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "optimality-gap", f"runs.policy={trained_run}", "--preset", "tiny"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    tmp_path = tmp_path / "out" / "tiny" / "optimality-gap"  # <out>/<preset>/<study>/
    for stem in ("optimality_gap", "optimality_gap_pareto"):
        assert (tmp_path / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC
        assert _read(tmp_path / f"{stem}.csv")
    methods = {"stay", "LAA", "RAA", "policy", "CMA-ES", "DE", "global"}
    table = {row["method"]: row for row in _read(tmp_path / "optimality_gap_table.csv")}
    assert set(table) == methods
    tasks = _read(tmp_path / "optimality_gap_tasks.csv")
    assert len(tasks) == 4 * len(methods)
    for task in range(4):
        mine = {row["method"]: row for row in tasks if int(row["task"]) == task}
        local = max(float(mine[name]["reward_pct_local"]) for name in ("CMA-ES", "DE"))
        assert local == pytest.approx(100.0, abs=1e-9)  # the local reference: the better one
        assert float(mine["global"]["reward_pct"]) == pytest.approx(100.0, abs=1e-9)
        for row in mine.values():  # every decision is a start of the global search
            assert float(row["reward_pct"]) <= 100.0 + 1e-9
        assert float(mine["stay"]["total_energy_j"]) <= 1e-9
        assert float(mine["CMA-ES"]["violated_pairs"]) == float(mine["DE"]["violated_pairs"]) == 0
    assert float(table["CMA-ES"]["latency_ms_per_task"]) > float(
        table["policy"]["latency_ms_per_task"]
    )
    pareto = _read(tmp_path / "optimality_gap_pareto.csv")
    assert {row["task"] for row in pareto} == {"0", "1"}
    points = [row for row in pareto if row["kind"] == "method"]
    assert len(points) == 2 * len(methods)
    for row in points:  # decisions seed NSGA-II: a feasible one is on the front or dominated
        if float(row["violated_pairs"]) == 0:
            assert float(row["front_rate_bps"]) >= float(row["rate_bps"]) * (1 - 1e-12)
    out = capsys.readouterr().out
    assert "policy" in out and "CMA-ES" in out and "reward (% global)" in out


@pytest.mark.parametrize(
    ("run", "message"),
    [
        ("{missing}", "key=value"),
        ("runs={missing}", "runs"),
        ("runs.x={missing}", "a run directory, got '{missing}'"),
    ],
    ids=["no_label", "no_dict", "missing_run"],
)
def test_cli_bad_runs_give_one_line(
    run: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "missing"
    argv = ["reproduce", "optimality-gap", run.format(missing=missing), "--preset", "tiny"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavcb: error: ")
    assert message.format(missing=missing) in lines[0]
    assert not (tmp_path / "out").exists()


def test_cli_run_of_another_scenario_is_an_error(
    trained_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "optimality-gap", f"runs.p={trained_run}", "--preset", "quick"]
    assert main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "scenario" in err and "num_uavs=3" in err
    assert not any(tmp_path.iterdir())


def test_runs_override_maps_labels_to_run_directories() -> None:
    config = OPTIMALITY_GAP.config("tiny", ["runs.HATRPO-UCB=runs/a", "runs.MAPPO=runs/b"])
    assert config.runs == {"HATRPO-UCB": "runs/a", "MAPPO": "runs/b"}
    assert config.tasks == OPTIMALITY_GAP_PRESETS["tiny"].tasks  # the rest of the preset
    assert OPTIMALITY_GAP_PRESETS["tiny"].runs == {}  # the preset itself is unchanged


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="pareto_tasks"):
        OptimalityGapConfig(tasks=2, pareto_tasks=3)
    with pytest.raises(ValueError, match="baselines"):
        OptimalityGapConfig(baselines=("hexagon",))
    with pytest.raises(ValueError, match="tasks"):
        OptimalityGapConfig(tasks=0)
    with pytest.raises(ValueError, match="energy_floor_j"):
        OptimalityGapConfig(energy_floor_j=-1.0)


def test_the_scenario_is_any_scenario_by_overrides() -> None:
    config = OPTIMALITY_GAP.config(
        "tiny", ["scenario.channel.carrier_frequency_hz=915e6", "scenario.num_uavs=4"]
    )
    assert config.scenario.channel.carrier_frequency_hz == 915e6
    assert config.scenario.num_uavs == 4


@pytest.mark.parametrize("study", ["optimality-gap", "position-error"])
def test_a_run_of_another_band_is_refused_naming_the_field(
    study: str, trained_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The run is N = 3 at 2.4 GHz; the study at N = 3 and 915 MHz refuses it (before, the
    position-error study compared only N and scored the run at the study's band)."""
    argv = ["reproduce", study, "--preset", "tiny", f"runs.p={trained_run}", "--out", str(tmp_path)]
    argv += ["scenario.channel.carrier_frequency_hz=915e6"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "channel=" in err and "915000000.0" in err
    assert "scenario.<field>" in err
    assert not any(tmp_path.iterdir())


def test_a_run_is_scored_under_a_hover_error_it_did_not_train_with(trained_run: Path) -> None:
    """The hover error is a deployment field: it may differ; a field of training may not."""
    from uavcb.evaluate import check_run_scenario
    from uavcb.runs import load_config
    from uavcb.validation import InputError

    trained = load_config(trained_run / "config.yaml").scenario
    erring = trained.with_(position_error_std_m=0.02, position_sync="closed")
    check_run_scenario("p", trained_run, trained, erring)  # accepted
    with pytest.raises(InputError, match=r"d_min_m=0\.5 \(study: 0\.4\)") as raised:
        check_run_scenario("p", trained_run, trained, erring.with_(d_min_m=0.4))
    assert "position_error_std_m" not in str(raised.value)
