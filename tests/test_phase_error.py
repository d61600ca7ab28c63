"""Phase-error study (paper Fig. 10): Monte Carlo against the closed form, limits, the CLI."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
import torch

from uavcb.cli import main
from uavcb.env.missions import PAPER_MISSION
from uavcb.evaluate import MissionFormation, link_geometry, mission_formations
from uavcb.physics import array_gain, transmission_rate
from uavcb.physics.sync import expected_gain
from uavcb.scenario import Scenario
from uavcb.studies.phase_error import (
    PHASE_ERROR,
    PhaseErrorConfig,
    concentration_for_fraction,
    phase_error_study,
)

F64 = torch.float64
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def laa() -> list[MissionFormation]:
    return mission_formations("laa")


def _compact_formation() -> MissionFormation:
    """16 UAVs on a 0.6 m-pitch 4 x 4 grid, heights spread over 1 m, unequal weights, serving
    the BS of mission leg 2 (a non-regular array, unlike LAA and RAA)."""
    generator = torch.Generator().manual_seed(8)
    grid = torch.stack(
        torch.meshgrid(*(torch.arange(4, dtype=F64),) * 2, indexing="ij"), dim=-1
    ).reshape(16, 2)
    z = 110.0 + torch.rand(16, 1, generator=generator, dtype=F64)
    positions = torch.cat((0.6 * grid, z), dim=-1)
    weights = 0.3 + 0.7 * torch.rand(16, generator=generator, dtype=F64)
    return MissionFormation(
        method="compact",
        leg=2,
        positions_m=positions,
        weights=weights,
        bs_position_m=torch.tensor(PAPER_MISSION.bs_positions_m[1], dtype=F64),
        scenario=Scenario(),
        rate_bps=math.nan,
        gain=math.nan,
    )


@pytest.mark.parametrize("gamma", [0.5, 3.0, 30.0])
def test_monte_carlo_matches_the_closed_form(gamma: float, laa: list[MissionFormation]) -> None:
    formations = [*laa, _compact_formation()]
    study = phase_error_study(formations, PhaseErrorConfig(concentrations=(gamma,), draws=20_000))
    for row in study.rows:
        # |AF|^2 has a relative spread ~1 at small gamma: 20 000 draws give ~0.7 % (1 sigma).
        assert row["gain_mc_mean"] == pytest.approx(row["gain_expected"], rel=0.02)
        # The rate is concave in the gain (Jensen): E[rate] <= rate(E[gain]), up to MC noise.
        assert row["rate_bps_mc_mean"] <= row["rate_bps_at_expected_gain"] * 1.01
        if gamma >= 30.0:  # small errors: the Jensen gap closes (at gamma = 0.5 it is ~6 %)
            assert row["rate_bps_mc_mean"] == pytest.approx(
                row["rate_bps_at_expected_gain"], rel=5e-3
            )
        assert row["rate_bps_mc_ci_low"] < row["rate_bps_mc_mean"] < row["rate_bps_mc_ci_high"]
        assert row["rate_bps_mc_p2_5"] <= row["rate_bps_mc_mean"] <= row["rate_bps_mc_p97_5"]
        assert row["rate_bps_mc_mean"] < row["rate_bps_perfect"]


def test_closed_form_gain_by_hand_for_an_uncoupled_array() -> None:
    """Elements far apart (sinc -> 0): E[G] = E|AF|^2 / sum I^2 = 1 + rho^2 (N - 1) for I = 1."""
    positions = torch.zeros(4, 3, dtype=F64)
    positions[:, 0] = torch.arange(4, dtype=F64) * 1e4
    weights = torch.ones(4, dtype=F64)
    theta, phi = torch.tensor(1.2, dtype=F64), torch.tensor(0.4, dtype=F64)
    gamma = 2.0
    rho = float(torch.special.i1(torch.tensor(gamma)) / torch.special.i0(torch.tensor(gamma)))
    gain = float(expected_gain(positions, weights, theta, phi, 0.125, gamma))
    assert gain == pytest.approx(1 + rho**2 * 3, rel=1e-4)
    perfect = float(array_gain(positions, weights, theta, phi, 0.125))
    assert float(expected_gain(positions, weights, theta, phi, 0.125, 1e12)) == pytest.approx(
        perfect, rel=1e-9
    )


def test_perfect_sync_limit_reproduces_the_env_rates(laa: list[MissionFormation]) -> None:
    study = phase_error_study(laa, PhaseErrorConfig(concentrations=(1e7,), draws=16))
    for formation, row in zip(laa, study.rows, strict=True):
        assert row["rate_bps_perfect"] == pytest.approx(formation.rate_bps, rel=1e-9)
        assert row["rate_bps_mc_mean"] == pytest.approx(formation.rate_bps, rel=1e-5)
    # The paper's Table III LAA rates (the mission is calibrated on them).
    assert study.rows[0]["rate_bps_perfect"] == pytest.approx(1.020e6, rel=1e-3)
    assert study.rows[1]["rate_bps_perfect"] == pytest.approx(1.793e7, rel=1e-3)


def test_rate_grows_with_gamma_and_fraction_root(laa: list[MissionFormation]) -> None:
    gammas = (0.5, 1.0, 2.0, 5.0, 10.0, 50.0, 100.0)
    study = phase_error_study(laa[:1], PhaseErrorConfig(concentrations=gammas, draws=8))
    closed = [row["rate_bps_at_expected_gain"] for row in study.rows]
    assert all(b > a for a, b in zip(closed, closed[1:], strict=False))
    # Paper Fig. 10: phase errors lower the rate, less and less as gamma grows.
    assert closed[0] < 0.2 * study.rows[0]["rate_bps_perfect"]
    assert closed[-1] > 0.98 * study.rows[0]["rate_bps_perfect"]
    formation = laa[0]
    gamma_90 = concentration_for_fraction(formation, 0.9)
    link = link_geometry(formation.positions_m, formation.bs_position_m)
    channel = formation.scenario.channel
    gain = expected_gain(
        formation.positions_m,
        formation.weights,
        link.theta_rad,
        link.phi_rad,
        channel.wavelength,
        gamma_90,
    )
    rate = transmission_rate(
        link.distance_m, link.elevation_deg, gain * 1.6, **channel.rate_kwargs()
    )
    assert float(rate) == pytest.approx(0.9 * formation.rate_bps, rel=1e-6)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="concentrations"):
        PhaseErrorConfig(concentrations=(1.0, -2.0))
    with pytest.raises(ValueError, match="draws"):
        PhaseErrorConfig(draws=1)
    with pytest.raises(ValueError, match="mission"):
        PhaseErrorConfig(mission="moon")
    assert PHASE_ERROR.config("tiny", ["run=runs/x"]).run == "runs/x"
    assert PHASE_ERROR.config("tiny").run == ""  # baselines only by default


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cli_reproduce_phase_error_with_a_run(
    trained_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "phase-error", f"run={trained_run}", "--preset", "tiny"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    folder = tmp_path / "tiny" / "phase-error"
    assert (folder / "phase_error.png").read_bytes()[:8] == PNG_MAGIC
    rows = _read(folder / "phase_error.csv")
    assert {row["method"] for row in rows} == {"LAA", "RAA", "hatrpo-ucb"}
    assert len(rows) == 3 * 2 * 4  # methods x legs x tiny gammas
    summary = _read(folder / "phase_error_summary.csv")
    assert len(summary) == 6
    out = capsys.readouterr().out
    assert "hatrpo-ucb" in out and "gamma_90" in out
    assert out.splitlines()[-1] == f"results in {folder}"


def test_cli_reproduce_phase_error_baselines_only(tmp_path: Path) -> None:
    assert main(["reproduce", "phase-error", "--preset", "tiny", "--out", str(tmp_path)]) == 0
    rows = _read(tmp_path / "tiny" / "phase-error" / "phase_error.csv")
    assert {row["method"] for row in rows} == {"LAA", "RAA"}


def test_cli_reproduce_phase_error_missing_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "no_run"
    argv = ["reproduce", "phase-error", f"run={missing}", "--preset", "tiny"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavcb: error: ") and "no_run" in lines[0]
    assert not (tmp_path / "out").exists()
