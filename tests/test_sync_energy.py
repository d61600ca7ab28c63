"""Synchronisation: one-bit feedback convergence, radio energies by hand, the study, the CLI."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from uavcb.cli import main
from uavcb.evaluate import mission_formations
from uavcb.physics.sync import (
    closed_loop_energy,
    coherent_power,
    master_slave_energy,
    one_bit_feedback,
    radio_rx_energy,
    radio_tx_energy,
)
from uavcb.studies.sync_energy import (
    SYNC_ENERGY_PRESETS,
    SyncEnergyConfig,
    sync_energy_study,
)

F64 = torch.float64
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _random_phases(runs: int, n: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return (2.0 * torch.rand(runs, n, generator=generator, dtype=F64) - 1.0) * math.pi


# --- one-bit feedback ----------------------------------------------------------------------------


@pytest.mark.parametrize("perturbation", ["uniform", "von_mises"])
def test_feedback_never_decreases_and_keeps_only_improvements(perturbation: str) -> None:
    weights = torch.linspace(0.3, 1.0, 16, dtype=F64)
    trace = one_bit_feedback(
        weights,
        _random_phases(32, 16, seed=1),
        300,
        0.3,
        perturbation,  # type: ignore[arg-type]
        generator=torch.Generator().manual_seed(2),
    )
    steps = trace.power.diff(dim=-1)
    assert trace.power.shape == (32, 301) and trace.accepted.shape == (32, 300)
    assert bool((steps[trace.accepted] > 0).all())  # a 1 bit: strictly better
    assert bool((steps[~trace.accepted] == 0).all())  # a 0 bit: reverted, unchanged
    assert 0 < float(trace.accepted.double().mean()) < 0.6
    # The reported power is the power of the phases kept.
    torch.testing.assert_close(coherent_power(weights, trace.phases), trace.power[:, -1])
    assert float(trace.power.max()) <= float(weights.sum()) ** 2 * (1 + 1e-12)


@pytest.mark.parametrize(
    ("perturbation", "weights"),
    [
        ("uniform", torch.ones(16, dtype=F64)),
        ("von_mises", torch.ones(16, dtype=F64)),
        ("uniform", torch.linspace(0.2, 1.0, 16, dtype=F64)),
    ],
    ids=["uniform", "von-mises", "uniform-unequal-weights"],
)
def test_feedback_converges_to_the_coherent_sum_for_16_uavs(
    perturbation: str, weights: torch.Tensor
) -> None:
    # Measured (1000 runs): the mean reaches 95 % of (sum I)^2 after ~205 generations with a
    # 0.2 rad step and ~99.5 % after 1000; from random phases it starts near 1 / N.
    trace = one_bit_feedback(
        weights,
        _random_phases(64, 16, seed=3),
        1000,
        0.2,
        perturbation,  # type: ignore[arg-type]
        generator=torch.Generator().manual_seed(4),
    )
    normalised = trace.power / float(weights.sum()) ** 2
    assert float(normalised[:, 0].mean()) < 0.2
    assert float(normalised[:, 100].mean()) < 0.9  # not done after the paper's 100 generations
    assert float(normalised[:, -1].mean()) > 0.98
    assert float(normalised[:, -1].min()) > 0.95


def test_feedback_is_seeded_and_validates() -> None:
    phases = _random_phases(4, 5, seed=0)
    weights = torch.ones(5, dtype=F64)
    runs = [
        one_bit_feedback(weights, phases, 20, 0.2, generator=torch.Generator().manual_seed(9))
        for _ in range(2)
    ]
    assert torch.equal(runs[0].power, runs[1].power)
    assert torch.equal(one_bit_feedback(weights, phases, 0, 0.2).power[:, 0], runs[0].power[:, 0])
    with pytest.raises(ValueError, match="step_rad"):
        one_bit_feedback(weights, phases, 5, 0.0)
    with pytest.raises(ValueError, match="generations"):
        one_bit_feedback(weights, phases, -1, 0.1)
    with pytest.raises(ValueError, match="perturbation"):
        one_bit_feedback(weights, phases, 5, 0.1, "gaussian")  # type: ignore[arg-type]


# --- radio energy ----------------------------------------------------------------------------


def test_first_order_radio_model_by_hand() -> None:
    # Heinzelman et al. 2000: E_tx = 50 nJ/bit k + 100 pJ/bit/m^2 k d^2, E_rx = 50 nJ/bit k.
    assert float(radio_tx_energy(2000, 100.0)) == pytest.approx(2000 * 50e-9 + 2000 * 100e-12 * 1e4)
    assert float(radio_rx_energy(2000)) == pytest.approx(1e-4)
    batch = radio_tx_energy(torch.tensor([1.0, 2.0], dtype=F64), torch.tensor([0.0, 10.0]))
    assert batch.tolist() == pytest.approx([50e-9, 2 * 50e-9 + 2 * 100e-12 * 100])


def test_closed_loop_energy_two_uavs_one_generation() -> None:
    """N = 2, one generation, 88-bit frames, BS 100 m away, 0.1 W pilots at 10 MHz."""
    energy = closed_loop_energy(2, 100.0, 88, 88, 0.1, 10e6)
    pilot = 2 * (50e-9 * 88 + 0.1 * 88 / 10e6)  # 2 x (4.4 uJ + 0.88 uJ) = 10.56 uJ
    feedback_rx = 2 * 50e-9 * 88  # 8.8 uJ
    feedback_tx = 50e-9 * 88 + 100e-12 * 88 * 100.0**2  # 4.4 uJ + 88 uJ = 92.4 uJ
    assert float(energy.uav_pilot_j) == pytest.approx(10.56e-6, rel=1e-12)
    assert float(energy.uav_pilot_j) == pytest.approx(pilot, rel=1e-12)
    assert float(energy.uav_feedback_rx_j) == pytest.approx(feedback_rx, rel=1e-12)
    assert float(energy.bs_feedback_tx_j) == pytest.approx(92.4e-6, rel=1e-12)
    assert float(energy.uav_j) == pytest.approx(19.36e-6, rel=1e-12)
    assert float(energy.link_j) == pytest.approx(pilot + feedback_rx + feedback_tx, rel=1e-12)


def test_master_slave_energy_two_uavs_and_master_choice() -> None:
    pair = torch.tensor([[0.0, 0.0, 100.0], [3.0, 0.0, 100.0]], dtype=F64)
    energy = master_slave_energy(pair, 184)
    tx = 50e-9 * 184 + 100e-12 * 184 * 9.0  # 9.2 uJ + 0.1656 uJ
    assert float(energy.range_m) == pytest.approx(3.0)
    assert float(energy.master_tx_j) == pytest.approx(tx, rel=1e-12)
    assert float(energy.slaves_rx_j) == pytest.approx(9.2e-6, rel=1e-12)
    assert float(energy.total_j) == pytest.approx(18.5656e-6, rel=1e-12)
    line = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]], dtype=F64)
    chosen = master_slave_energy(line, 8)  # farthest slave: 5, 4, 5 m -> the middle UAV
    assert int(chosen.master) == 1 and float(chosen.range_m) == pytest.approx(4.0)
    assert float(chosen.slaves_rx_j) == pytest.approx(2 * 8 * 50e-9)


# --- the study and the command ---------------------------------------------------------------


def test_study_accounts_energy_per_generation_and_cumulatively() -> None:
    formations = mission_formations("laa")
    config = SyncEnergyConfig(runs=4, generations=120, energy_generations=100)
    study = sync_energy_study(formations, config)
    assert len(study.convergence) == 121 and len(study.energy) == 2 * 120
    assert study.config == config and study.method == "LAA"
    for formation, entry in zip(formations, study.summary, strict=True):
        distance = float(
            torch.linalg.vector_norm(formation.positions_m.mean(0) - formation.bs_position_m)
        )
        closed = closed_loop_energy(16, distance, 88, 88, 0.1, 10e6)
        beacon = master_slave_energy(formation.positions_m, 184)
        assert entry["bs_distance_m"] == pytest.approx(distance)
        assert entry["closed_uav_j_per_gen"] == pytest.approx(float(closed.uav_j))
        assert entry["closed_bs_cum_j_paper"] == pytest.approx(100 * float(closed.bs_feedback_tx_j))
        assert entry["open_cum_j_paper"] == pytest.approx(100 * float(beacon.total_j))
        # LAA: UAVs 0.5 m apart on a 7.5 m line; the 1-centre master reaches all within 4 m.
        assert entry["beacon_range_m"] == pytest.approx(4.0)
        rows = [row for row in study.energy if row["leg"] == formation.leg]
        assert rows[-1]["closed_uav_cum_j"] == pytest.approx(120 * float(closed.uav_j))
        assert rows[9]["open_cum_j"] == pytest.approx(10 * float(beacon.total_j))
    # At the paper's scale the UAVs' share stays far below 1 J, the BS's feedback at 9.3 km not.
    assert study.summary[0]["closed_uav_cum_j_paper"] < 0.05
    assert study.summary[0]["open_cum_j_paper"] < 0.05
    assert study.summary[0]["closed_bs_cum_j_paper"] > 1.0
    with pytest.raises(ValueError, match="energy_generations"):
        SyncEnergyConfig(generations=50, energy_generations=100)


def test_cli_reproduce_sync_energy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "sync-energy", "--preset", "tiny", "--out", str(tmp_path)]) == 0
    tmp_path = tmp_path / "tiny" / "sync-energy"  # <out>/<preset>/<study>/
    assert (tmp_path / "sync_energy.png").read_bytes()[:8] == PNG_MAGIC
    for name in ("sync_energy.csv", "sync_energy_convergence.csv", "sync_energy_summary.csv"):
        with (tmp_path / name).open(newline="") as handle:
            assert list(csv.DictReader(handle))
    with (tmp_path / "sync_energy_convergence.csv").open(newline="") as handle:
        convergence = list(csv.DictReader(handle))
    assert len(convergence) == SYNC_ENERGY_PRESETS["tiny"].generations + 1
    mean = [float(row["power_norm_mean_uniform"]) for row in convergence]
    assert all(b >= a for a, b in zip(mean, mean[1:], strict=False))
    out = capsys.readouterr().out
    assert "95% of coherent" in out and "100 generations" in out
    assert "(LAA formation)" in out and out.splitlines()[-1] == f"results in {tmp_path}"


def test_cli_reproduce_sync_energy_of_the_raa_formation(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``formation=raa``: the beacon distances are RAA's 4 x 4 grid of 0.5 m pitch, whose best
    master (an inner element) reaches the far corner two pitches away in x and y: sqrt(2) m
    (LAA's 7.5 m line needs 4 m)."""
    argv = ["reproduce", "sync-energy", "formation=raa", "--preset", "tiny"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    assert "(RAA formation)" in capsys.readouterr().out
    path = tmp_path / "tiny" / "sync-energy" / "sync_energy_summary.csv"
    with path.open(newline="") as handle:
        summary = list(csv.DictReader(handle))
    assert len(summary) == 2
    for row in summary:
        assert float(row["beacon_range_m"]) == pytest.approx(math.sqrt(2.0), rel=1e-9)


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--preset", "huge"], "--preset"),
        (["formation=nowhere"], "nowhere"),
        (["mission=moon"], "mission"),
    ],
)
def test_cli_reproduce_sync_energy_bad_input(
    argv: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["reproduce", "sync-energy", *argv, "--out", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavcb: error: ") and named in lines[0]
    assert not any(tmp_path.iterdir())
