"""Rotary-wing propulsion power (Zeng 2019, paper Eq. 7-8) and the flight rule (paper Eq. 9)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from uavcb.physics import (
    GRAVITY,
    RotorParams,
    climb_power,
    descent_power,
    flight_energy,
    max_endurance_speed,
    max_range_speed,
    propulsion_power,
)

ROTOR = RotorParams()
MASS_KG = 2.0


def zeng_power_numpy(v: np.ndarray) -> np.ndarray:
    """Zeng 2019 Eq. 12, written out independently in numpy (paper Table II parameters)."""
    p_b, p_i, u_tip, v0, d0, rho, s, a = 79.76, 88.66, 120.0, 4.03, 0.6, 1.225, 0.05, 0.503
    blade = p_b * (1 + 3 * v**2 / u_tip**2)
    induced = p_i * np.sqrt(np.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2))
    parasite = 0.5 * d0 * rho * s * a * v**3
    return blade + induced + parasite


# --- propulsion power --------------------------------------------------------------------------


def test_hover_power_is_blade_plus_induced() -> None:
    assert float(propulsion_power(0.0)) == pytest.approx(168.42, rel=1e-12)


@pytest.mark.parametrize(
    ("speed", "expected_w"),
    [(5.0, 143.534), (10.0, 125.944), (20.0, 178.198), (30.0, 356.174)],
)
def test_power_matches_zeng_2019_values(speed: float, expected_w: float) -> None:
    assert float(propulsion_power(speed)) == pytest.approx(expected_w, rel=1e-3)


def test_max_endurance_speed_and_power() -> None:
    v_me = max_endurance_speed()
    assert v_me == pytest.approx(10.214, rel=1e-3)
    assert float(propulsion_power(v_me)) == pytest.approx(125.92, rel=1e-3)


def test_max_endurance_speed_is_a_stationary_minimum() -> None:
    v = torch.tensor(max_endurance_speed(), dtype=torch.float64, requires_grad=True)
    (slope,) = torch.autograd.grad(propulsion_power(v), v)
    assert abs(float(slope)) < 1e-5  # W per m/s
    grid = torch.linspace(0.0, 40.0, 4001, dtype=torch.float64)
    assert float(propulsion_power(grid).min()) >= float(propulsion_power(v.detach())) - 1e-9


def test_max_range_speed() -> None:
    v_mr = max_range_speed()
    assert v_mr == pytest.approx(18.292, rel=1e-3)
    # Tangent through the origin: P'(v_mr) = P(v_mr) / v_mr.
    v = torch.tensor(v_mr, dtype=torch.float64, requires_grad=True)
    power = propulsion_power(v)
    (slope,) = torch.autograd.grad(power, v)
    assert float(slope) == pytest.approx(float(power.detach()) / v_mr, rel=1e-6)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_power_is_batched_in_float32_and_float64(dtype: torch.dtype) -> None:
    speeds = torch.linspace(0.0, 40.0, 24, dtype=torch.float64).reshape(2, 3, 4)
    power = propulsion_power(speeds.to(dtype))
    assert power.shape == (2, 3, 4)
    assert power.dtype == dtype
    expected = zeng_power_numpy(speeds.numpy())
    rel = 1e-5 if dtype == torch.float32 else 1e-12
    np.testing.assert_allclose(power.double().numpy(), expected, rtol=rel)


def test_power_with_custom_rotor_parameters() -> None:
    # Without drag, blade advance term and induced power only P_B remains.
    power = propulsion_power(torch.tensor([0.0, 7.0, 25.0]), P_B=50.0, P_I=0.0, d0=0.0, U_tip=1e12)
    torch.testing.assert_close(power, torch.full((3,), 50.0), rtol=1e-6, atol=0.0)


# --- vertical flight ---------------------------------------------------------------------------


@pytest.mark.parametrize("model", ["heuristic", "momentum"])
def test_vertical_power_at_zero_speed_is_hover(model: str) -> None:
    assert float(climb_power(0.0, MASS_KG, model)) == pytest.approx(168.42, rel=1e-12)
    assert float(descent_power(0.0, MASS_KG, model)) == pytest.approx(168.42, rel=1e-12)


@pytest.mark.parametrize("model", ["heuristic", "momentum"])
def test_climb_power_increases_with_speed(model: str) -> None:
    speeds = torch.linspace(0.0, 20.0, 201, dtype=torch.float64)
    assert bool((climb_power(speeds, MASS_KG, model).diff() > 0).all())


@pytest.mark.parametrize("model", ["heuristic", "momentum"])
def test_descent_never_recovers_energy(model: str) -> None:
    speeds = torch.linspace(0.01, 30.0, 300, dtype=torch.float64)
    assert float(descent_power(speeds, MASS_KG, model).min()) >= ROTOR.P_B - 1e-9


def test_vertical_model_unknown_raises() -> None:
    with pytest.raises(ValueError, match="vertical model"):
        climb_power(5.0, MASS_KG, "bogus")
    with pytest.raises(ValueError, match="vertical model"):
        descent_power(5.0, MASS_KG, "bogus")


# --- flight rule (Eq. 9) -----------------------------------------------------------------------


def test_staying_in_place_costs_nothing() -> None:
    points = torch.tensor([[0.0, 0.0, 100.0], [12.5, -3.0, 117.0]], dtype=torch.float64)
    cost = flight_energy(points, points.clone())
    assert torch.equal(cost.energy_j, torch.zeros(2, dtype=torch.float64))
    assert torch.equal(cost.time_s, torch.zeros(2, dtype=torch.float64))


def test_horizontal_leg_at_max_endurance_speed() -> None:
    v_me = max_endurance_speed()
    start = torch.tensor([[-50.0, -50.0, 110.0], [3.0, 4.0, 100.0]], dtype=torch.float64)
    end = torch.tensor([[50.0, 50.0, 110.0], [0.0, 0.0, 100.0]], dtype=torch.float64)
    distance = np.array([math.hypot(100.0, 100.0), 5.0])
    cost = flight_energy(start, end)
    np.testing.assert_allclose(cost.time_s.numpy(), distance / v_me, rtol=1e-12)
    np.testing.assert_allclose(
        cost.energy_j.numpy(), distance / v_me * float(propulsion_power(v_me)), rtol=1e-12
    )


@pytest.mark.parametrize("model", ["heuristic", "momentum"])
def test_climbing_costs_more_than_descending(model: str) -> None:
    low = torch.tensor([1.0, 2.0, 100.0], dtype=torch.float64)
    high = torch.tensor([1.0, 2.0, 120.0], dtype=torch.float64)
    up = flight_energy(low, high, vertical_model=model)
    down = flight_energy(high, low, vertical_model=model)
    assert float(up.energy_j) > float(down.energy_j) > 0.0
    v_me = max_endurance_speed()
    assert float(up.time_s) == pytest.approx(20.0 / v_me, rel=1e-12)
    assert float(down.time_s) == pytest.approx(20.0 / v_me, rel=1e-12)
    expected_up = 20.0 / v_me * float(climb_power(v_me, MASS_KG, model))
    assert float(up.energy_j) == pytest.approx(expected_up, rel=1e-12)


def test_heuristic_climb_minus_descent_is_potential_energy() -> None:
    low = torch.tensor([0.0, 0.0, 100.0], dtype=torch.float64)
    high = torch.tensor([0.0, 0.0, 117.0], dtype=torch.float64)
    for mass in (1.0, 2.0, 3.5):
        up = flight_energy(low, high, mass_kg=mass, vertical_model="heuristic")
        down = flight_energy(high, low, mass_kg=mass, vertical_model="heuristic")
        gap = float(up.energy_j - down.energy_j)
        assert gap == pytest.approx(mass * GRAVITY * 17.0, rel=1e-12)


def test_custom_speeds_are_honoured() -> None:
    v_h, v_c, v_d = 15.0, 3.0, 2.0
    start = torch.tensor([[0.0, 0.0, 100.0], [0.0, 0.0, 110.0]], dtype=torch.float64)
    end = torch.tensor([[18.0, 24.0, 110.0], [18.0, -24.0, 100.0]], dtype=torch.float64)
    cost = flight_energy(start, end, horizontal_speed=v_h, climb_speed=v_c, descent_speed=v_d)
    p = zeng_power_numpy(np.array([v_h, v_c, v_d]))
    horizontal_energy = 30.0 / v_h * p[0]
    expected_energy = [
        horizontal_energy + 10.0 / v_c * (p[1] + MASS_KG * GRAVITY * v_c),
        horizontal_energy + 10.0 / v_d * p[2],
    ]
    np.testing.assert_allclose(
        cost.time_s.numpy(), [30 / v_h + 10 / v_c, 30 / v_h + 10 / v_d], rtol=1e-12
    )
    np.testing.assert_allclose(cost.energy_j.numpy(), expected_energy, rtol=1e-12)


@pytest.mark.parametrize("name", ["horizontal_speed", "climb_speed", "descent_speed"])
@pytest.mark.parametrize("bad", [0.0, -3.0, math.nan])
def test_invalid_speed_raises(name: str, bad: float) -> None:
    point = torch.zeros(3, dtype=torch.float64)
    with pytest.raises(ValueError, match=name):
        flight_energy(point, point + 1.0, **{name: bad})


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_flight_energy_broadcasts_batch_shapes(dtype: torch.dtype, generator) -> None:
    start = torch.rand(4, 16, 3, generator=generator, dtype=torch.float64) * 100.0
    end = torch.rand(16, 3, generator=generator, dtype=torch.float64) * 100.0
    cost = flight_energy(start.to(dtype), end.to(dtype))
    assert cost.energy_j.shape == cost.time_s.shape == (4, 16)
    assert cost.energy_j.dtype == cost.time_s.dtype == dtype
    single = flight_energy(start[2, 5], end[5])
    rel = 1e-5 if dtype == torch.float32 else 1e-12
    assert float(cost.energy_j[2, 5]) == pytest.approx(float(single.energy_j), rel=rel)
    assert float(cost.time_s[2, 5]) == pytest.approx(float(single.time_s), rel=rel)
