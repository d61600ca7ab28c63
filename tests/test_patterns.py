"""Beam patterns: peak in the steered direction, closed-form gain, textbook beam widths, CLI."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.optimize import brentq

from uavcb.baselines.geometric import linear_formation
from uavcb.cli import main
from uavcb.env.missions import PAPER_MISSION
from uavcb.evaluate import mission_formations
from uavcb.physics import array_gain, directivity_quadrature, wavelength
from uavcb.physics.patterns import beam_pattern, pattern_cut, pattern_map
from uavcb.scenario import Scenario
from uavcb.studies.patterns import PATTERNS
from uavcb.validation import InputError

F64 = torch.float64
LAMBDA = wavelength(2.4e9)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _line(n: int, spacing: float, axis: int = 0) -> torch.Tensor:
    positions = torch.zeros(n, 3, dtype=F64)
    positions[:, axis] = (torch.arange(n, dtype=F64) - (n - 1) / 2) * spacing
    return positions


def _half_power_psi(n: int) -> float:
    """psi with |sin(n psi / 2) / (n sin(psi / 2))|^2 = 1/2 (uniform linear array)."""

    def excess(psi: float) -> float:
        return (math.sin(n * psi / 2) / (n * math.sin(psi / 2))) ** 2 - 0.5

    return brentq(excess, 1e-9, 2 * math.pi / n)


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("uavcb: error: ")
    return err[0]


@pytest.mark.parametrize("spacing_wavelengths", [0.5, 4.0028])
def test_ula_broadside_beam_width_matches_textbook(spacing_wavelengths: float) -> None:
    """N = 16 along x, steered broadside (+y): HPBW = 2 asin(psi_h / (k d)) ~ 0.886 lambda/(N d).

    0.5 lambda is the textbook array; 4.0028 lambda is d_min = 0.5 m at 2.4 GHz (the LAA)."""
    n, d = 16, spacing_wavelengths * LAMBDA
    cut = pattern_cut(
        _line(n, d), torch.ones(n, dtype=F64), math.pi / 2, math.pi / 2, LAMBDA, "phi"
    )
    k = 2 * math.pi / LAMBDA
    exact = 2 * math.asin(_half_power_psi(n) / (k * d))
    assert cut.hpbw_rad == pytest.approx(exact, rel=1e-6)
    assert cut.hpbw_rad == pytest.approx(0.886 * LAMBDA / (n * d), rel=0.03)
    assert cut.peak_rad == pytest.approx(math.pi / 2, abs=1e-12)
    assert cut.main_lobe_rad[0] < math.pi / 2 < cut.main_lobe_rad[1]
    # The phi cut of a line passes through its mirror beam (-y): a 0 dB lobe either way.
    assert cut.psl_db == pytest.approx(0.0, abs=1e-3)


def test_ula_side_lobe_level_matches_array_factor() -> None:
    """N = 16 along z, broadside: the first side lobe of sin(N psi/2) / (N sin(psi/2))."""
    n = 16
    cut = pattern_cut(
        _line(n, LAMBDA / 2, axis=2), torch.ones(n, dtype=F64), math.pi / 2, 0.0, LAMBDA, "theta"
    )
    psi = np.linspace(2 * math.pi / n, 4 * math.pi / n, 200_001)
    first_side_lobe = 10 * np.log10(np.max((np.sin(n * psi / 2) / (n * np.sin(psi / 2))) ** 2))
    assert first_side_lobe == pytest.approx(-13.15, abs=0.02)
    assert cut.psl_db == pytest.approx(first_side_lobe, abs=0.02)
    assert cut.hpbw_rad == pytest.approx(0.886 * 2 / n, rel=0.03)


def test_grating_lobes_of_the_laa_are_full_strength() -> None:
    """4 lambda spacing: grating lobes as high as the main lobe (PSL = 0 dB), by physics."""
    positions = linear_formation(Scenario())
    cut = pattern_cut(positions, torch.ones(16, dtype=F64), 1.6, math.pi / 4, LAMBDA, "phi")
    assert cut.psl_db == pytest.approx(0.0, abs=1e-3)
    assert cut.peak_rad == pytest.approx(math.pi / 4, abs=1e-12)


def test_peak_in_steered_direction_and_gain_is_closed_form() -> None:
    generator = torch.Generator().manual_seed(4)
    positions = 1.5 * torch.rand(8, 3, generator=generator, dtype=F64)
    weights = 0.2 + 0.8 * torch.rand(8, generator=generator, dtype=F64)
    bs = torch.tensor([900.0, -400.0, -120.0], dtype=F64)
    pattern = beam_pattern(positions, weights, bs, LAMBDA, resolution=201)
    theta0 = torch.tensor(pattern.theta_bs_rad, dtype=F64)
    phi0 = torch.tensor(pattern.phi_bs_rad, dtype=F64)
    closed = float(array_gain(positions, weights, theta0, phi0, LAMBDA))
    quadrature = float(
        directivity_quadrature(positions, weights, theta0, phi0, LAMBDA, n_theta=300, n_phi=300)
    )
    assert pattern.gain == pytest.approx(closed, rel=1e-12)
    assert closed == pytest.approx(quadrature, rel=1e-3)
    for cut in (pattern.theta_cut, pattern.phi_cut):
        # |AF| = sum I only in the steered direction: the global maximum of each cut, 0 dB.
        assert cut.angle_rad[np.argmax(cut.power_db)] == pytest.approx(cut.steer_rad, abs=1e-12)
        assert float(cut.power_db.max()) == pytest.approx(0.0, abs=1e-9)
        assert cut.peak_rad == pytest.approx(cut.steer_rad, abs=1e-12)
        assert cut.peak_gain == pytest.approx(closed, rel=1e-9)
        assert cut.psl_db < 0.0
    assert float(np.nanmax(pattern.uv_map.power_db)) <= 1e-9
    assert float(pattern.local_map.power_db.max()) <= 1e-9
    # The u-v map's brightest pixel lies next to the BS direction.
    u, v = np.meshgrid(pattern.uv_map.u, pattern.uv_map.v)
    brightest = np.nanargmax(pattern.uv_map.power_db)
    step = pattern.uv_map.u[1] - pattern.uv_map.u[0]
    assert abs(u.flat[brightest] - pattern.uv_map.bs_uv[0]) <= step
    assert abs(v.flat[brightest] - pattern.uv_map.bs_uv[1]) <= step


def test_uv_map_is_masked_outside_the_visible_disc() -> None:
    uv = pattern_map(_line(4, 0.5), torch.ones(4, dtype=F64), 2.0, 0.3, LAMBDA, resolution=41)
    u, v = np.meshgrid(uv.u, uv.v)
    assert np.all(np.isnan(uv.power_db[u**2 + v**2 > 1.0]))
    assert not np.any(np.isnan(uv.power_db[u**2 + v**2 <= 1.0]))


def test_mission_formations_of_the_laa() -> None:
    formations = mission_formations("laa")
    assert [f.leg for f in formations] == [1, 2]
    slots = linear_formation(Scenario())
    for formation, bs in zip(formations, PAPER_MISSION.bs_positions_m, strict=True):
        assert formation.method == "LAA"
        ordered = formation.positions_m[formation.positions_m[:, 0].argsort()]
        torch.testing.assert_close(ordered, slots, rtol=0.0, atol=1e-9)
        torch.testing.assert_close(formation.bs_position_m, torch.tensor(bs, dtype=F64))
        pattern = beam_pattern(
            formation.positions_m, formation.weights, formation.bs_position_m, LAMBDA, 4001, 21
        )
        assert pattern.gain == pytest.approx(formation.gain, rel=1e-9)


def test_bad_source_and_axis() -> None:
    with pytest.raises(
        InputError, match=r"must be one of \['laa', 'raa', 'stay'\] or a run directory"
    ):
        mission_formations("no/such/run")
    with pytest.raises(ValueError, match="axis"):
        pattern_cut(_line(2, 0.5), torch.ones(2, dtype=F64), 1.0, 0.0, LAMBDA, "psi")


def _reproduce_patterns(out: Path, *overrides: str) -> int:
    """``uavcb reproduce patterns key=value ... --preset tiny --out OUT``."""
    return main(["reproduce", "patterns", *overrides, "--preset", "tiny", "--out", str(out)])


def _read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_cli_reproduce_patterns(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One figure per source and leg, each cut normalised to its 0 dB peak; the table lists
    both cuts of every leg with their -3 dB widths."""
    assert _reproduce_patterns(tmp_path, "sources=[laa]", "resolution=61") == 0
    folder = tmp_path / "tiny" / "patterns"
    for leg in (1, 2):
        png = folder / f"pattern_laa_leg{leg}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC
        rows = _read(folder / f"pattern_laa_leg{leg}.csv")
        assert {row["axis"] for row in rows} == {"theta", "phi"}
        assert max(float(row["power_db"]) for row in rows) == pytest.approx(0.0, abs=1e-9)
    assert sorted(path.name for path in folder.glob("*.png")) == [
        "pattern_laa_leg1.png",
        "pattern_laa_leg2.png",
    ]
    out = capsys.readouterr().out
    assert "Beam patterns steered to each leg's BS" in out and "-3 dB width (deg)" in out
    table = [line.split() for line in out.splitlines()]
    for leg in ("1", "2"):
        assert sum(words[:2] == ["LAA", leg] for words in table) == 2  # theta and phi cuts
    assert out.splitlines()[-1] == f"results in {folder}"


def test_cli_reproduce_patterns_of_a_run(trained_run: Path, tmp_path: Path) -> None:
    assert _reproduce_patterns(tmp_path, f"sources=[laa,{trained_run}]", "resolution=41") == 0
    folder = tmp_path / "tiny" / "patterns"
    for source in ("laa", trained_run.name):
        for leg in (1, 2):
            assert (folder / f"pattern_{source}_leg{leg}.png").read_bytes()[:8] == PNG_MAGIC


def test_two_runs_of_one_algorithm_keep_their_own_figures(
    trained_run: Path, tmp_path: Path
) -> None:
    other = Path(shutil.copytree(trained_run, tmp_path / "other"))
    sources = f"sources=[{trained_run},{other}]"
    assert _reproduce_patterns(tmp_path / "out", sources, "resolution=41") == 0
    assert len(list((tmp_path / "out" / "tiny" / "patterns").glob("*.png"))) == 2 * 2


def test_patterns_config_overrides() -> None:
    config = PATTERNS.config("tiny", ["sources=[laa,raa]", "resolution=101"])
    assert (config.sources, config.resolution) == (("laa", "raa"), 101)
    assert PATTERNS.config("quick").sources == ("laa", "raa")


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        (["sources=[]"], "sources must name at least one"),
        (["resolution=3"], "resolution must be an integer >= 16, got 3"),
        (["resolution=one"], "resolution"),
        (["mission=moon"], "moon"),
        (["sources=[missing_run_dir]"], "missing_run_dir"),
    ],
)
def test_cli_reproduce_patterns_bad_input(
    overrides: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _reproduce_patterns(tmp_path, *overrides) == 2
    assert named in _one_error_line(capsys)
    assert not any(tmp_path.iterdir())
