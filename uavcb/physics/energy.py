"""Rotary-wing propulsion power and the energy of the paper's flight rule.

Horizontal power: Zeng, Xu & Zhang, "Energy minimization for wireless communication with
rotary-wing UAV" (2019), paper Eq. 7 (``eq:energy_comsumption_2D``). Vertical flight is not
specified by the paper; two models are offered (``docs/assumptions.md``):

* ``"heuristic"`` — Zeng's closed-form approximation (paper Eq. 8, ``eq:energy_comsumption_3D``):
  climbing at speed v costs ``P(v) + m g v``, descending costs ``P(v)`` (no energy recovered);
* ``"momentum"`` — axial momentum theory: climb ``P_B + P_I v_i/v_0 + m g v`` with the climb
  induced velocity ``v_i = v_0 (sqrt((v / 2 v_0)^2 + 1) - v / 2 v_0)``; descent with the
  windmill-brake solution for ``v >= 2 v_0`` and Leishman's empirical vortex-ring curve below
  (normalised to the hover induced velocity at 0 m/s),
  the shaft power floored at the blade-profile power (no energy recovered).

The flight rule (paper Eq. 9, ``eq:energy_comsumption_ind``): a horizontal leg at ``v_H``, then a
vertical leg at ``v_C`` (climb) or ``v_D`` (descent); ``E = P_H t_H + P_C t_C + P_D t_D``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, NamedTuple

import torch
from scipy.optimize import minimize_scalar
from torch import Tensor

__all__ = [
    "GRAVITY",
    "RotorParams",
    "propulsion_power",
    "max_endurance_speed",
    "max_range_speed",
    "climb_power",
    "descent_power",
    "PowerSpeed",
    "power_vs_speed",
    "FlightCost",
    "flight_energy",
]

GRAVITY = 9.80665
"""Standard gravitational acceleration [m/s^2]."""

VerticalModel = Literal["heuristic", "momentum"]

# Leishman, "Principles of Helicopter Aerodynamics", Eq. 2.132: empirical induced velocity in
# the vortex-ring state, v_i / v_h = K + k1 x + k2 x^2 + k3 x^3 + k4 x^4 for -2 <= x = V_c/v_h <= 0.
_VORTEX_RING_COEFFS = (1.15, -1.125, -1.372, -1.718, -0.655)


@dataclass(frozen=True, kw_only=True)
class RotorParams:
    """Zeng 2019 rotary-wing parameters (paper Table II)."""

    P_B: float = 79.76
    """Blade profile power in hover [W]."""
    P_I: float = 88.66
    """Induced power in hover [W]."""
    U_tip: float = 120.0
    """Tip speed of the rotor blade [m/s]."""
    v0: float = 4.03
    """Mean rotor induced velocity in hover [m/s]."""
    d0: float = 0.6
    """Fuselage drag ratio."""
    rho: float = 1.225
    """Air density [kg/m^3]."""
    s: float = 0.05
    """Rotor solidity."""
    A: float = 0.503
    """Rotor disc area [m^2]."""

    def as_kwargs(self) -> dict[str, float]:
        """The parameters as keyword arguments of :func:`propulsion_power`."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def propulsion_power(
    speed: Tensor | float,
    P_B: float = 79.76,
    P_I: float = 88.66,
    U_tip: float = 120.0,
    v0: float = 4.03,
    d0: float = 0.6,
    rho: float = 1.225,
    s: float = 0.05,
    A: float = 0.503,
) -> Tensor:
    """Propulsion power of straight level flight at ``speed`` (paper Eq. 7).

    ``P(v) = P_B (1 + 3 v^2 / U_tip^2) + P_I (sqrt(1 + v^4 / 4 v0^4) - v^2 / 2 v0^2)^(1/2)
    + d0 rho s A v^3 / 2``.

    Args:
        speed: ``[...]`` horizontal speed [m/s] (a float gives a 0-d float64 tensor).

    Returns:
        ``[...]`` power [W].
    """
    v = _as_tensor(speed)
    v2 = v.square()
    blade = P_B * (1.0 + 3.0 * v2 / U_tip**2)
    induced = P_I * torch.sqrt(torch.sqrt(1.0 + v2.square() / (4.0 * v0**4)) - v2 / (2.0 * v0**2))
    parasite = 0.5 * d0 * rho * s * A * v2 * v
    return blade + induced + parasite


def _as_tensor(value: Tensor | float) -> Tensor:
    """A tensor as it is; a Python number as a float64 0-d tensor."""
    return value if isinstance(value, Tensor) else torch.tensor(value, dtype=torch.float64)


def _argmin_speed(cost, upper: float = 60.0) -> float:
    result = minimize_scalar(cost, bounds=(1e-3, upper), method="bounded", options={"xatol": 1e-7})
    return float(result.x)


def max_endurance_speed(**rotor: float) -> float:
    """Maximum-endurance speed ``argmin_v P(v)`` [m/s] (~10.21 m/s with paper defaults)."""
    return _argmin_speed(lambda v: float(propulsion_power(v, **rotor)))


def max_range_speed(**rotor: float) -> float:
    """Maximum-range speed ``argmin_v P(v) / v`` [m/s] (~18.29 m/s with paper defaults)."""
    return _argmin_speed(lambda v: float(propulsion_power(v, **rotor)) / v)


def climb_power(
    speed: Tensor | float, mass_kg: float, model: VerticalModel = "heuristic", **rotor: float
) -> Tensor:
    """Power of a vertical climb at ``speed`` [m/s], in W (model: see the module docstring)."""
    v = _as_tensor(speed)
    weight = mass_kg * GRAVITY
    if model == "heuristic":
        return propulsion_power(v, **rotor) + weight * v
    if model == "momentum":
        params = RotorParams(**rotor)
        ratio = v / (2.0 * params.v0)
        induced = params.v0 * (torch.sqrt(ratio.square() + 1.0) - ratio)
        return params.P_B + params.P_I * induced / params.v0 + weight * v
    raise ValueError(f"vertical model must be 'heuristic' or 'momentum', got {model!r}")


def descent_power(
    speed: Tensor | float, mass_kg: float, model: VerticalModel = "heuristic", **rotor: float
) -> Tensor:
    """Power of a vertical descent at ``speed`` [m/s] (positive downward), in W.

    No energy is recovered in either model: the power never falls below the blade-profile power
    of the ``"momentum"`` model, and the ``"heuristic"`` model keeps ``P(v)``.
    """
    v = _as_tensor(speed)
    if model == "heuristic":
        return propulsion_power(v, **rotor)
    if model == "momentum":
        params = RotorParams(**rotor)
        x = v / params.v0
        windmill = params.v0 * (x / 2.0 - torch.sqrt(torch.clamp(x.square() / 4.0 - 1.0, min=0.0)))
        k0, k1, k2, k3, k4 = _VORTEX_RING_COEFFS
        xc = -x
        # Normalised to 1 at hover: Leishman's K = 1.15 is an induced-power factor that Zeng's
        # P_I already contains (so descent at 0 m/s costs exactly the hover power).
        vortex_ring = params.v0 * (k0 + k1 * xc + k2 * xc**2 + k3 * xc**3 + k4 * xc**4) / k0
        induced = torch.where(x >= 2.0, windmill, vortex_ring)
        shaft = params.P_I * induced / params.v0 - mass_kg * GRAVITY * v
        return params.P_B + torch.clamp(shaft, min=0.0)
    raise ValueError(f"vertical model must be 'heuristic' or 'momentum', got {model!r}")


@dataclass(frozen=True, kw_only=True)
class PowerSpeed:
    """Propulsion power versus speed, horizontal and vertical (paper Fig. 2), float64."""

    speed_mps: Tensor
    """``[S]`` distinct speeds, increasing, with V_me and V_mr among them [m/s]."""
    power_w_horizontal: Tensor
    """``[S]`` level flight P(v) (paper Eq. 7) [W]."""
    power_w_climb_heuristic: Tensor
    """``[S]`` climb, ``"heuristic"`` model [W]."""
    power_w_descent_heuristic: Tensor
    """``[S]`` descent, ``"heuristic"`` model [W]."""
    power_w_climb_momentum: Tensor
    """``[S]`` climb, ``"momentum"`` model [W]."""
    power_w_descent_momentum: Tensor
    """``[S]`` descent, ``"momentum"`` model [W]."""
    v_me_mps: float
    """Maximum-endurance speed argmin P(v) [m/s]."""
    v_mr_mps: float
    """Maximum-range speed argmin P(v) / v [m/s]."""


def power_vs_speed(speeds_mps: Tensor, mass_kg: float, **rotor: float) -> PowerSpeed:
    """Horizontal, climb and descent propulsion power versus speed (paper Fig. 2).

    Horizontal: P(v) of paper Eq. 7. Vertical, both models (module docstring): ``heuristic``
    (climb P(v) + m g v, descent P(v), paper Eq. 8 as a power) and ``momentum`` (axial momentum
    theory). The exact V_me and V_mr are inserted into the speed grid.

    Args:
        speeds_mps: ``[S0]`` float64 speeds [m/s], each >= 0.
        mass_kg: UAV mass of the vertical models [kg].
        rotor: :class:`RotorParams` fields (paper defaults where absent).

    Returns:
        :class:`PowerSpeed` at the distinct speeds of ``speeds_mps``, V_me and V_mr, sorted.
    """
    v_me = max_endurance_speed(**rotor)
    v_mr = max_range_speed(**rotor)
    speeds = torch.unique(torch.cat((speeds_mps, speeds_mps.new_tensor([v_me, v_mr]))))
    return PowerSpeed(
        speed_mps=speeds,
        power_w_horizontal=propulsion_power(speeds, **rotor),
        power_w_climb_heuristic=climb_power(speeds, mass_kg, "heuristic", **rotor),
        power_w_descent_heuristic=descent_power(speeds, mass_kg, "heuristic", **rotor),
        power_w_climb_momentum=climb_power(speeds, mass_kg, "momentum", **rotor),
        power_w_descent_momentum=descent_power(speeds, mass_kg, "momentum", **rotor),
        v_me_mps=v_me,
        v_mr_mps=v_mr,
    )


class FlightCost(NamedTuple):
    """Energy and duration of a flight under the paper's rule."""

    energy_j: Tensor
    """``[...]`` propulsion energy [J]."""
    time_s: Tensor
    """``[...]`` flight time [s]."""


@lru_cache(maxsize=64)
def _energy_per_metre(
    mass_kg: float,
    speeds: tuple[float | None, float | None, float | None],
    vertical_model: VerticalModel,
    rotor_items: tuple[tuple[str, float], ...],
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Leg speeds (v_H, v_C, v_D) [m/s] and energies per metre of each leg [J/m]."""
    rotor = dict(rotor_items)
    v_me = max_endurance_speed(**rotor) if None in speeds else math.nan
    v_h, v_c, v_d = (v_me if v is None else v for v in speeds)
    for name, value in zip(
        ("horizontal_speed", "climb_speed", "descent_speed"), (v_h, v_c, v_d), strict=True
    ):
        if not value > 0:
            raise ValueError(f"{name} must be > 0 m/s, got {value}")
    per_metre = (
        float(propulsion_power(v_h, **rotor)) / v_h,
        float(climb_power(v_c, mass_kg, vertical_model, **rotor)) / v_c,
        float(descent_power(v_d, mass_kg, vertical_model, **rotor)) / v_d,
    )
    return (v_h, v_c, v_d), per_metre


def flight_energy(
    start: Tensor,
    end: Tensor,
    mass_kg: float = 2.0,
    horizontal_speed: float | None = None,
    climb_speed: float | None = None,
    descent_speed: float | None = None,
    vertical_model: VerticalModel = "heuristic",
    **rotor: float,
) -> FlightCost:
    """Energy of flying from ``start`` to ``end``: horizontal leg, then vertical (paper Eq. 9).

    ``E = P_H(v_H) d / v_H + P_C(v_C) dh_up / v_C + P_D(v_D) dh_down / v_D``.
    Leg powers are constants of the speeds, computed once per parameter set (cached).

    Args:
        start: ``[..., 3]`` start positions [m].
        end: ``[..., 3]`` end positions [m], broadcastable with ``start``.
        mass_kg: UAV mass [kg].
        horizontal_speed, climb_speed, descent_speed: leg speeds [m/s]; ``None`` means the
            horizontal maximum-endurance speed (paper: all legs at their ME speed).
        vertical_model: ``"heuristic"`` or ``"momentum"`` (module docstring).
        **rotor: :class:`RotorParams` fields.

    Returns:
        :class:`FlightCost` of ``[...]`` tensors in the dtype of ``start``.
    """
    (v_h, v_c, v_d), (e_h, e_c, e_d) = _energy_per_metre(
        mass_kg,
        (horizontal_speed, climb_speed, descent_speed),
        vertical_model,
        tuple(sorted(rotor.items())),
    )
    delta = end - start
    horizontal = torch.hypot(delta[..., 0], delta[..., 1])  # a norm over a last axis is slow
    up = torch.clamp(delta[..., 2], min=0.0)
    down = torch.clamp(-delta[..., 2], min=0.0)
    energy = e_h * horizontal + e_c * up + e_d * down
    time = horizontal / v_h + up / v_c + down / v_d
    return FlightCost(energy, time)
