"""Beam patterns of the UVAA steered to a BS: cuts through the BS direction with their metrics,
and maps.

A pattern is ``|AF(theta, phi)|^2`` (paper Eq. 5, isotropic elements) of a formation whose
phases are compensated toward the BS (Eq. 6), in dB relative to its peak ``(sum I)^2`` (reached
in the BS direction, since every ``I_i >= 0``). Three views:

* a theta cut (``theta`` in ``[0, pi]`` at ``phi = phi_BS``) and a phi cut (``phi`` in
  ``[-pi, pi)`` at ``theta = theta_BS``), each with its metrics computed on the samples: the
  main lobe is the lobe that contains the BS direction; its -3 dB edges are bracketed by the
  samples and solved on the pattern (Brent's method); the peak side-lobe level (PSL) is the
  highest local maximum outside the main lobe (bounded by its first minima on either side),
  in dB;
* a u-v map of the hemisphere toward the ground (``u = sin t cos p``, ``v = sin t sin p``,
  ``cos t = -sqrt(1 - u^2 - v^2)``), and a (theta, phi) map of a window around the BS.

Elements 0.5 m = 4 lambda apart (d_min at 2.4 GHz) make every regular formation (LAA, RAA)
produce grating lobes as strong as the main lobe: their PSL is 0 dB, by physics, not by error.

Pure functions of positions, weights and wavelength, in float64 on the CPU; they return numpy
arrays and floats (drawn by :func:`uavcb.plotting.patterns.plot_beam_pattern`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import brentq
from torch import Tensor

from uavcb.physics.array import (
    array_factor,
    array_gain,
    array_power_integral,
    direction_to,
    pairwise_distances,
    steering_phases,
)

__all__ = [
    "AngularMap",
    "BeamPattern",
    "PatternCut",
    "PatternMap",
    "angular_map",
    "beam_pattern",
    "pattern_cut",
    "pattern_map",
]

_DTYPE = torch.float64
_DB_FLOOR = -80.0
"""Patterns are clipped below this level [dB] (nulls are -inf)."""
_HALF_POWER_DB = 10.0 * math.log10(0.5)
"""The "-3 dB" level of the beam width: half power, -3.0103 dB."""


# ----------------------------------------------------------------------------- patterns


@dataclass(frozen=True, kw_only=True)
class PatternCut:
    """A 1-D cut of the normalised pattern through the BS direction, with its metrics."""

    axis: str
    """``"theta"`` (theta varies at phi_BS) or ``"phi"`` (phi varies at theta_BS)."""
    angle_rad: np.ndarray
    """``[M]`` the varying angle [rad], increasing (the steering angle is one sample)."""
    power_db: np.ndarray
    """``[M]`` ``|AF|^2 / (sum I)^2`` [dB], clipped at -80 dB."""
    steer_rad: float
    """The BS direction on this axis [rad]."""
    peak_rad: float
    """Angle of the cut's maximum [rad] (with grating lobes: the one nearest the BS)."""
    peak_gain: float
    """``|AF|^2 / U_0`` at the cut's maximum (linear directivity, ``U_0 = I^T S I``)."""
    main_lobe_rad: tuple[float, float]
    """-3 dB edges of the main lobe [rad] (solved on the pattern, not the samples)."""
    hpbw_rad: float
    """Half-power (-3 dB) beam width in this angle [rad]."""
    hpbw_arc_rad: float
    """The same width as an arc on the unit sphere [rad] (phi cut: times sin theta_BS)."""
    psl_db: float
    """Peak side-lobe level: highest local maximum outside the main lobe [dB] (-inf: none)."""
    psl_rad: float
    """Angle of that side lobe [rad] (NaN: none)."""


@dataclass(frozen=True, kw_only=True)
class PatternMap:
    """The normalised pattern over the hemisphere toward the ground, on a u-v grid."""

    u: np.ndarray
    """``[M]`` ``sin(theta) cos(phi)`` grid."""
    v: np.ndarray
    """``[M]`` ``sin(theta) sin(phi)`` grid."""
    power_db: np.ndarray
    """``[M, M]`` (rows: v, columns: u) ``|AF|^2 / (sum I)^2`` [dB]; NaN outside the disc."""
    bs_uv: tuple[float, float]
    """The BS direction in (u, v)."""


@dataclass(frozen=True, kw_only=True)
class AngularMap:
    """The normalised pattern on a (theta, phi) grid around the BS direction."""

    theta_rad: np.ndarray
    """``[M]`` polar angles [rad]."""
    phi_rad: np.ndarray
    """``[M]`` azimuths [rad]."""
    power_db: np.ndarray
    """``[M, M]`` (rows: theta, columns: phi) ``|AF|^2 / (sum I)^2`` [dB]."""


@dataclass(frozen=True, kw_only=True)
class BeamPattern:
    """Cuts and map of one steered formation."""

    theta_cut: PatternCut
    """Theta varies at phi = phi_BS."""
    phi_cut: PatternCut
    """Phi varies at theta = theta_BS."""
    uv_map: PatternMap
    """The lower hemisphere."""
    local_map: AngularMap
    """A (theta, phi) window around the BS: 3 -3 dB widths of each cut on either side."""
    theta_bs_rad: float
    """Polar angle of the BS [rad]."""
    phi_bs_rad: float
    """Azimuth of the BS [rad]."""
    gain: float
    """Closed-form gain toward the BS, ``(sum I)^2 / (I^T S I)`` (linear)."""
    aperture_m: float
    """Largest distance between two UAVs [m]."""
    wavelength_m: float
    """Carrier wavelength [m]."""


class _SteeredPattern:
    """``|AF|^2 / (sum I)^2`` of one formation steered to (theta_s, phi_s), in float64.

    The steering phases are computed once; directions are evaluated in chunks.
    """

    _CHUNK = 1 << 15

    def __init__(
        self,
        positions_m: Tensor,
        weights: Tensor,
        theta_rad: float,
        phi_rad: float,
        wavelength_m: float,
    ) -> None:
        self.positions = positions_m.to(_DTYPE)
        self.weights = weights.to(_DTYPE)
        self.wavelength_m = wavelength_m
        self.phases = steering_phases(
            self.positions,
            torch.tensor(theta_rad, dtype=_DTYPE),
            torch.tensor(phi_rad, dtype=_DTYPE),
            wavelength_m,
        )

    def power(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Normalised power at the directions ``theta, phi`` (same shape, [rad])."""
        flat_theta, flat_phi = np.ravel(theta), np.ravel(phi)
        power = np.empty(flat_theta.size)
        norm = self.weights.sum().square()
        for start in range(0, power.size, self._CHUNK):
            part = slice(start, start + self._CHUNK)
            af = array_factor(
                self.positions,
                self.weights,
                self.phases,
                torch.from_numpy(flat_theta[part]),
                torch.from_numpy(flat_phi[part]),
                self.wavelength_m,
            )
            power[part] = ((af.real.square() + af.imag.square()) / norm).numpy()
        return power.reshape(np.shape(theta))

    def db(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """:meth:`power` in dB."""
        return _to_db(self.power(theta, phi))


def _to_db(power: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.maximum(10.0 * np.log10(power), _DB_FLOOR)


def _cut_metrics(
    angle: np.ndarray,
    db: np.ndarray,
    steer_index: int,
    periodic: bool,
    db_at: Callable[[float], float],
) -> tuple[float, tuple[float, float], float, float]:
    """Main-lobe peak angle, -3 dB edges, PSL (relative to that peak) and its angle of a cut.

    The -3 dB edges are bracketed by the samples and then solved on the pattern itself
    (``db_at``, Brent's method), so their accuracy does not depend on the sampling.

    A periodic cut is first rotated so that the steering sample sits in the middle, with its
    angles unwrapped around it; the search then never crosses the wrap.
    """
    m = angle.size
    if periodic:
        period = 2.0 * math.pi
        shift = m // 2 - steer_index
        steer = angle[steer_index]
        angle = steer + np.mod(np.roll(angle, shift) - steer + period / 2, period) - period / 2
        db = np.roll(db, shift)
        steer_index = m // 2
    peak = steer_index  # climb to the top of the lobe that holds the steering direction
    for step in (1, -1):
        while 0 <= peak + step < m and db[peak + step] > db[peak]:
            peak += step
    level = db[peak] + _HALF_POWER_DB
    edges, bounds = [], []
    for step in (-1, 1):
        i = peak
        while 0 <= i + step < m and db[i + step] >= level:
            i += step
        j = i + step
        if 0 <= j < m:  # interpolate the crossing in dB between samples i and j
            low, high = sorted((float(angle[i]), float(angle[j])))
            edges.append(brentq(lambda a: db_at(a) - level, low, high, xtol=1e-13))
        else:
            edges.append(float(angle[i]))
        while 0 <= i + step < m and db[i + step] <= db[i]:  # on to the first minimum
            i += step
        bounds.append(i)
    left, right = np.roll(db, 1), np.roll(db, -1)
    if not periodic:
        left[0], right[-1] = -np.inf, -np.inf
    side = (db >= left) & (db >= right)
    side[bounds[0] : bounds[1] + 1] = False
    if not side.any():
        return float(angle[peak]), (edges[0], edges[1]), -math.inf, math.nan
    lobe = int(np.flatnonzero(side)[np.argmax(db[side])])
    psl_angle = math.remainder(float(angle[lobe]), 2 * math.pi) if periodic else float(angle[lobe])
    return float(angle[peak]), (edges[0], edges[1]), float(db[lobe] - db[peak]), psl_angle


def _samples(count_hint: int, low: float, high: float, steer: float, endpoint: bool) -> np.ndarray:
    grid = np.linspace(low, high, count_hint, endpoint=endpoint)
    return np.unique(np.append(grid, steer))


def pattern_cut(
    positions_m: Tensor,
    weights: Tensor,
    theta_bs_rad: float,
    phi_bs_rad: float,
    wavelength_m: float,
    axis: str,
    num_points: int | None = None,
) -> PatternCut:
    """A cut of the pattern of the formation steered to (theta_BS, phi_BS), with its metrics.

    Args:
        positions_m: ``[N, 3]`` UAV positions [m].
        weights: ``[N]`` excitation current weights, >= 0, not all 0.
        theta_bs_rad: polar angle of the steering direction [rad].
        phi_bs_rad: azimuth of the steering direction [rad].
        wavelength_m: carrier wavelength [m].
        axis: ``"theta"`` or ``"phi"``.
        num_points: samples of the cut (theta: over pi, phi: over 2 pi); default 20 per
            ``lambda / aperture`` rad (the beam-width scale, ~18 per -3 dB width), between
            4001 and 400001.

    Returns:
        :class:`PatternCut`.
    """
    if axis not in ("theta", "phi"):
        raise ValueError(f"axis must be 'theta' or 'phi', got {axis!r}")
    positions = positions_m.to(_DTYPE)
    weights = weights.to(_DTYPE)
    if not bool((weights >= 0).all()) or float(weights.sum()) <= 0:
        raise ValueError("weights must be >= 0 and not all 0")
    span = math.pi if axis == "theta" else 2.0 * math.pi
    if num_points is None:
        aperture = float(pairwise_distances(positions).max())
        beam = wavelength_m / max(aperture, wavelength_m)
        num_points = int(min(max(20 * span / beam, 4001), 400_001))
    pattern = _SteeredPattern(positions, weights, theta_bs_rad, phi_bs_rad, wavelength_m)
    if axis == "theta":
        angle = _samples(num_points, 0.0, math.pi, theta_bs_rad, endpoint=True)
        steer, arc, fixed = theta_bs_rad, 1.0, phi_bs_rad
    else:
        wrapped = math.remainder(phi_bs_rad, 2 * math.pi)
        angle = _samples(num_points, -math.pi, math.pi, wrapped, endpoint=False)
        steer, arc, fixed = wrapped, abs(math.sin(theta_bs_rad)), theta_bs_rad

    def power_along(values: np.ndarray) -> np.ndarray:
        other = np.full_like(values, fixed)
        return pattern.power(values, other) if axis == "theta" else pattern.power(other, values)

    power = power_along(angle)
    db = _to_db(power)
    steer_index = int(np.argmin(np.abs(angle - steer)))

    def db_at(value: float) -> float:
        return float(_to_db(power_along(np.array([value])))[0])

    peak_rad, edges, psl, psl_rad = _cut_metrics(angle, db, steer_index, axis == "phi", db_at)
    peak = int(np.argmin(np.abs(np.angle(np.exp(1j * (angle - peak_rad))))))
    average = float(array_power_integral(positions, weights, pattern.phases, wavelength_m))
    peak_gain = float(power[peak]) * float(weights.sum()) ** 2 / average
    width = edges[1] - edges[0]
    return PatternCut(
        axis=axis,
        angle_rad=angle,
        power_db=db,
        steer_rad=steer,
        peak_rad=float(angle[peak]),
        peak_gain=peak_gain,
        main_lobe_rad=edges,
        hpbw_rad=width,
        hpbw_arc_rad=width * arc,
        psl_db=psl,
        psl_rad=psl_rad,
    )


def pattern_map(
    positions_m: Tensor,
    weights: Tensor,
    theta_bs_rad: float,
    phi_bs_rad: float,
    wavelength_m: float,
    resolution: int = 401,
) -> PatternMap:
    """The normalised pattern over the lower hemisphere on a ``resolution^2`` u-v grid.

    Args:
        positions_m: ``[N, 3]`` UAV positions [m].
        weights: ``[N]`` excitation current weights.
        theta_bs_rad: polar angle of the steering direction [rad].
        phi_bs_rad: azimuth of the steering direction [rad].
        wavelength_m: carrier wavelength [m].
        resolution: grid points per axis (u and v in [-1, 1]).
    """
    if resolution < 3:
        raise ValueError(f"resolution must be >= 3, got {resolution}")
    pattern = _SteeredPattern(positions_m, weights, theta_bs_rad, phi_bs_rad, wavelength_m)
    axis = np.linspace(-1.0, 1.0, resolution)
    u, v = np.meshgrid(axis, axis)
    rho2 = u**2 + v**2
    inside = rho2 <= 1.0
    theta = np.pi - np.arcsin(np.sqrt(np.minimum(rho2, 1.0)))  # cos(theta) <= 0
    phi = np.arctan2(v, u)
    db = np.full(u.shape, np.nan)
    db[inside] = pattern.db(theta[inside], phi[inside])
    sin_theta = math.sin(theta_bs_rad)
    return PatternMap(
        u=axis,
        v=axis,
        power_db=db,
        bs_uv=(sin_theta * math.cos(phi_bs_rad), sin_theta * math.sin(phi_bs_rad)),
    )


def angular_map(
    positions_m: Tensor,
    weights: Tensor,
    theta_bs_rad: float,
    phi_bs_rad: float,
    wavelength_m: float,
    half_widths_rad: tuple[float, float],
    resolution: int = 201,
) -> AngularMap:
    """The normalised pattern on a (theta, phi) grid centred on the steering direction.

    Args:
        positions_m: ``[N, 3]`` UAV positions [m].
        weights: ``[N]`` excitation current weights.
        theta_bs_rad: polar angle of the steering direction [rad].
        phi_bs_rad: azimuth of the steering direction [rad].
        wavelength_m: carrier wavelength [m].
        half_widths_rad: half extents of the window in theta and phi [rad].
        resolution: grid points per axis.
    """
    pattern = _SteeredPattern(positions_m, weights, theta_bs_rad, phi_bs_rad, wavelength_m)
    half_theta, half_phi = half_widths_rad
    theta = np.linspace(
        max(theta_bs_rad - half_theta, 0.0), min(theta_bs_rad + half_theta, math.pi), resolution
    )
    phi = np.linspace(
        phi_bs_rad - min(half_phi, math.pi), phi_bs_rad + min(half_phi, math.pi), resolution
    )
    grid_theta, grid_phi = np.meshgrid(theta, phi, indexing="ij")
    return AngularMap(theta_rad=theta, phi_rad=phi, power_db=pattern.db(grid_theta, grid_phi))


def beam_pattern(
    positions_m: Tensor,
    weights: Tensor,
    bs_position_m: Tensor,
    wavelength_m: float,
    num_points: int | None = None,
    resolution: int = 401,
) -> BeamPattern:
    """Both cuts and the u-v map of a formation steered to a BS (seen from its centroid).

    Args:
        positions_m: ``[N, 3]`` UAV positions [m].
        weights: ``[N]`` excitation current weights.
        bs_position_m: ``[3]`` BS position [m].
        wavelength_m: carrier wavelength [m].
        num_points: samples per cut (see :func:`pattern_cut`).
        resolution: u-v grid points per axis.
    """
    positions = positions_m.to(_DTYPE)
    weights = weights.to(_DTYPE)
    theta_bs, phi_bs, _ = direction_to(positions.mean(dim=-2), bs_position_m.to(_DTYPE))
    theta, phi = float(theta_bs), float(phi_bs)
    cuts = {
        axis: pattern_cut(positions, weights, theta, phi, wavelength_m, axis, num_points)
        for axis in ("theta", "phi")
    }
    gain = float(array_gain(positions, weights, theta_bs, phi_bs, wavelength_m))
    half_widths = (3.0 * cuts["theta"].hpbw_rad, 3.0 * cuts["phi"].hpbw_rad)
    return BeamPattern(
        theta_cut=cuts["theta"],
        phi_cut=cuts["phi"],
        uv_map=pattern_map(positions, weights, theta, phi, wavelength_m, resolution),
        local_map=angular_map(positions, weights, theta, phi, wavelength_m, half_widths),
        theta_bs_rad=theta,
        phi_bs_rad=phi,
        gain=gain,
        aperture_m=float(pairwise_distances(positions).max()),
        wavelength_m=wavelength_m,
    )
