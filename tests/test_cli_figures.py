"""The physics figures through ``uavcb reproduce rate-distance|energy-speed``: files written into
``<out>/<preset>/<study>/``, their content, and one-line input errors; the link budget of
:mod:`uavcb.physics.link_budget` itself against the paper's equations."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from uavcb.cli import main
from uavcb.physics.link_budget import distance_at_rate, rate_vs_distance
from uavcb.plotting import save_table_csv

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SPEED_OF_LIGHT = 299_792_458.0


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def _reference_rate(distance_m: float, altitude_m: float = 110.0, n: int = 16) -> float:
    """Paper Eq. 1-6 from scratch, 10 MHz: n isotropic UAVs on a line along x spaced 0.5 m,
    uniformly excited, BS on the ground at azimuth pi/4 (the default of the figure)."""
    wavelength = SPEED_OF_LIGHT / 2.4e9
    k = 2 * math.pi / wavelength
    dx = np.subtract.outer(np.arange(n), np.arange(n)) * 0.5
    slant = math.hypot(distance_m, altitude_m)
    # Steered phases differ by k u.(r_m - r_n), u . x_hat = sin(theta) cos(phi).
    u_x = distance_m / slant * math.cos(math.pi / 4)
    kd = k * np.abs(dx)
    sinc = np.divide(np.sin(kd), kd, out=np.ones_like(kd), where=kd > 0)
    gain = n**2 / (np.cos(k * u_x * dx) * sinc).sum()
    elevation_deg = math.degrees(math.atan2(altitude_m, distance_m))
    p_los = 1 / (1 + 10 * math.exp(-0.6 * (elevation_deg - 10)))
    attenuation = p_los * 10**0.3 + (1 - p_los) * 10**2.3
    channel = 1 / ((4 * math.pi * 2.4e9 / SPEED_OF_LIGHT) ** 2 * slant**2 * attenuation)
    noise_w = 10 ** ((-157 - 30) / 10) * 10e6
    return 10e6 * math.log2(1 + channel * n * 0.1 * gain / noise_w)


def _nearest(rows: list[dict[str, str]], key: str, value: float) -> dict[str, str]:
    return min(rows, key=lambda row: abs(float(row[key]) - value))


def _reproduce(study: str, out: Path, *overrides: str) -> int:
    """``uavcb reproduce STUDY key=value ... --out OUT`` (the overrides right after the study:
    see :func:`test_overrides_may_follow_the_options`)."""
    return main(["reproduce", study, *overrides, "--out", str(out), "--no-progress"])


def test_rate_distance_writes_png_csv_and_table(tmp_path: Path, capsys) -> None:
    assert _reproduce("rate-distance", tmp_path) == 0
    folder = tmp_path / "quick" / "rate-distance"
    png = folder / "rate_distance.png"
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 20_000
    rows = _read_csv(folder / "rate_distance.csv")
    distance = np.array([float(r["distance_m"]) for r in rows])
    cb = np.array([float(r["rate_bps_cb"]) for r in rows])
    single = np.array([float(r["rate_bps_single"]) for r in rows])
    assert distance[0] == pytest.approx(500.0) and distance[-1] == pytest.approx(20_000.0)
    assert np.all(np.diff(distance) > 0)
    assert np.all(np.diff(cb) < 0) and np.all(np.diff(single) < 0)
    # G P_t / P_single = 16 x 16: the CB rate is far above the single UAV's everywhere.
    assert np.all(cb > 10 * single)
    for target_m, band in ((1_000.0, (2.5e7, 3.2e7)), (10_000.0, (7.5e5, 1.0e6))):
        row = _nearest(rows, "distance_m", target_m)
        rate = float(row["rate_bps_cb"])
        assert band[0] < rate < band[1]
        assert rate == pytest.approx(_reference_rate(float(row["distance_m"])), rel=1e-9)
    table = capsys.readouterr().out
    assert table.splitlines()[-1] == f"results in {folder}"
    for km in ("1.0", "2.0", "5.0", "10.0", "20.0"):
        assert any(line.split()[:1] == [km] for line in table.splitlines()), km


def test_rate_distance_table_iii_distances(tmp_path: Path, capsys) -> None:
    """With B = 10 MHz the paper's LAA rates fall at ~9.32 km (BS 1) and ~1.60 km (BS 2)."""
    assert _reproduce("rate-distance", tmp_path) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if "Table III" in line]
    far_km, near_km = (float(line.split(" at ")[1].split()[0]) for line in lines)
    assert far_km == pytest.approx(9.32, abs=0.05)
    assert near_km == pytest.approx(1.60, abs=0.02)


def test_link_budget_matches_the_equations_and_inverts() -> None:
    """4 UAVs at 105 m (not the figure's array): the rate of Eq. 1-6 from scratch at two
    distances, and :func:`distance_at_rate` finds those distances back from the rates."""
    positions = torch.tensor([[(i - 1.5) * 0.5, 0.0, 105.0] for i in range(4)], dtype=torch.float64)
    link = {"azimuth_rad": math.pi / 4, "total_power_w": 0.4, "single_power_w": 0.1}
    distances = (800.0, 3_000.0)
    curve = rate_vs_distance(
        positions, torch.tensor(distances, dtype=torch.float64), bandwidth=10e6, **link
    )
    for distance, rate in zip(distances, curve.rate_bps_cb.tolist(), strict=True):
        assert rate == pytest.approx(_reference_rate(distance, 105.0, 4), rel=1e-9)
        found = distance_at_rate(rate, positions, bandwidth=10e6, **link)
        assert found == pytest.approx(distance, rel=1e-8)


def test_energy_speed_csv_minimum_at_v_me(tmp_path: Path) -> None:
    assert _reproduce("energy-speed", tmp_path) == 0
    folder = tmp_path / "quick" / "energy-speed"
    assert (folder / "energy_speed.png").read_bytes()[:8] == PNG_MAGIC
    rows = _read_csv(folder / "energy_speed.csv")
    speed = np.array([float(r["speed_mps"]) for r in rows])
    horizontal = np.array([float(r["power_w_horizontal"]) for r in rows])
    assert speed[0] == 0.0 and speed[-1] == pytest.approx(30.0)
    assert horizontal[0] == pytest.approx(79.76 + 88.66)  # hover: P_B + P_I
    minimum = speed[np.argmin(horizontal)]
    assert minimum == pytest.approx(10.21, abs=0.01)
    marks = {r["mark"]: float(r["speed_mps"]) for r in rows if r["mark"]}
    assert marks["V_me"] == minimum
    assert marks["V_mr"] == pytest.approx(18.29, abs=0.01)
    for model in ("heuristic", "momentum"):
        climb = np.array([float(r[f"power_w_climb_{model}"]) for r in rows])
        assert np.all(climb[1:] > horizontal[1:])
    descent = np.array([float(r["power_w_descent_heuristic"]) for r in rows])
    np.testing.assert_allclose(descent, horizontal, rtol=1e-12)


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("uavcb: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_unknown_study_is_one_line_usage_error(tmp_path: Path, capsys) -> None:
    assert _reproduce("no-such-figure", tmp_path) == 2
    assert "no-such-figure" in _one_error_line(capsys)
    assert not any(tmp_path.iterdir())


def test_negative_bandwidth_names_the_field(tmp_path: Path, capsys) -> None:
    assert _reproduce("rate-distance", tmp_path, "bandwidth_hz=-1") == 2
    assert "bandwidth_hz must be" in _one_error_line(capsys)
    assert not any(tmp_path.iterdir())


def test_bandwidth_override_scales_the_rates(tmp_path: Path, capsys) -> None:
    """``bandwidth_hz=2e7`` doubles B: the rate B log2(1 + SNR) with the noise power N0 B
    doubled, checked against the paper's equations at every distance of the figure."""
    assert _reproduce("rate-distance", tmp_path, "bandwidth_hz=2e7") == 0
    rows = _read_csv(tmp_path / "quick" / "rate-distance" / "rate_distance.csv")
    for row in rows[::40]:
        distance = float(row["distance_m"])
        at_10_mhz = _reference_rate(distance)
        snr = 2 ** (at_10_mhz / 10e6) - 1
        assert float(row["rate_bps_cb"]) == pytest.approx(2e7 * math.log2(1 + snr / 2), rel=1e-9)
    assert "B = 20 MHz" in capsys.readouterr().out


def test_overrides_may_follow_the_options(tmp_path: Path, capsys) -> None:
    argv = ["reproduce", "rate-distance", "--out", str(tmp_path), "bandwidth_hz=2e7"]
    assert main(argv) == 0, capsys.readouterr().err
    assert "B = 20 MHz" in capsys.readouterr().out


def test_bad_thread_count_is_one_line_error(monkeypatch, tmp_path: Path, capsys) -> None:
    monkeypatch.setenv("UAVCB_NUM_THREADS", "zero")
    assert _reproduce("energy-speed", tmp_path) == 2
    assert "UAVCB_NUM_THREADS" in _one_error_line(capsys)


def test_save_table_csv_round_trip(tmp_path: Path) -> None:
    rows = [{"a_m": 0.1, "b": "x"}, {"a_m": 1 / 3, "b": ""}]
    path = save_table_csv(rows, tmp_path / "sub" / "t.csv")
    back = _read_csv(path)
    assert [float(r["a_m"]) for r in back] == [0.1, 1 / 3]
    assert [r["b"] for r in back] == ["x", ""]
