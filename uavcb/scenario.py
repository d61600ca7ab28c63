"""Every physical and scenario parameter of the paper, as frozen dataclasses with paper defaults.

``Scenario()`` is the paper's setting (Sec. 5.1 and Table II): 16 UAVs of 2 kg in a
100 m x 100 m area at 100-120 m altitude, d_min = 0.5 m, 0.1 W per UAV at 2.4 GHz, noise
-157 dBm/Hz, path-loss exponent 2, mu_LoS = 3 dB, mu_NLoS = 23 dB, C = 10, D = 0.6.
Parameters the paper leaves open are fields too, with the choices of ``docs/assumptions.md``.

Every dataclass validates itself on construction and raises ``ValueError`` with a one-line
message naming the field and its value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, get_args

from uavcb.physics.channel import wavelength
from uavcb.physics.energy import RotorParams, VerticalModel, max_endurance_speed
from uavcb.physics.position import SYNC_LOOPS
from uavcb.validation import check_choice, check_non_negative, check_positive

__all__ = ["UAVParams", "ChannelParams", "Scenario"]


def _require(condition: bool, name: str, value: Any, rule: str) -> None:
    if not condition:
        raise ValueError(f"{name} must be {rule}, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class UAVParams:
    """One rotary-wing UAV: mass, rotor (Zeng 2019, paper Table II) and flight speeds."""

    mass_kg: float = 2.0
    """UAV mass m_UAV [kg]."""
    rotor: RotorParams = field(default_factory=RotorParams)
    """Rotor and airframe parameters of the propulsion model (paper Eq. 7)."""
    horizontal_speed: float | None = None
    """Horizontal leg speed v_H [m/s]; None = maximum-endurance speed (~10.21 m/s)."""
    climb_speed: float | None = None
    """Climb speed v_C [m/s]; None = the horizontal maximum-endurance speed (assumption)."""
    descent_speed: float | None = None
    """Descent speed v_D [m/s]; None = the horizontal maximum-endurance speed (assumption)."""
    vertical_model: str = "heuristic"
    """Vertical flight power: 'heuristic' (Zeng, paper Eq. 8) or 'momentum' (axial momentum
    theory). A plain ``str`` checked here, not a ``Literal``: OmegaConf < 2.4 (pinned by hydra)
    rejects ``Literal`` fields of structured configs."""

    def __post_init__(self) -> None:
        check_positive(self, "mass_kg")
        check_positive(self.rotor, *(f.name for f in fields(self.rotor)))
        for name in ("horizontal_speed", "climb_speed", "descent_speed"):
            if getattr(self, name) is not None:
                check_positive(self, name)
        check_choice(self, "vertical_model", get_args(VerticalModel))

    @property
    def max_endurance_speed(self) -> float:
        """Horizontal maximum-endurance speed of this rotor [m/s]."""
        return max_endurance_speed(**self.rotor.as_kwargs())

    def flight_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :func:`uavcb.physics.flight_energy` for this UAV."""
        return {
            "mass_kg": self.mass_kg,
            "horizontal_speed": self.horizontal_speed,
            "climb_speed": self.climb_speed,
            "descent_speed": self.descent_speed,
            "vertical_model": self.vertical_model,
            **self.rotor.as_kwargs(),
        }


@dataclass(frozen=True, kw_only=True)
class ChannelParams:
    """Radio link of the UVAA to a ground BS (paper Sec. 3.1 and 5.1)."""

    carrier_frequency_hz: float = 2.4e9
    """Carrier frequency f_c [Hz]."""
    tx_power_per_uav_w: float = 0.1
    """Transmit power of one UAV [W]; the UVAA's total is N times this."""
    bandwidth_hz: float = 10e6
    """Transmission bandwidth B [Hz] (not given by the paper; assumption: 10 MHz)."""
    noise_psd_dbm_hz: float = -157.0
    """Noise power spectral density [dBm/Hz]."""
    path_loss_exponent: float = 2.0
    """Path-loss exponent alpha."""
    mu_los_db: float = 3.0
    """Additional attenuation of LoS links [dB]."""
    mu_nlos_db: float = 23.0
    """Additional attenuation of NLoS links [dB]."""
    los_C: float = 10.0
    """Environment parameter C of the LoS probability (paper Eq. 1)."""
    los_D: float = 0.6
    """Environment parameter D of the LoS probability (paper Eq. 1)."""
    efficiency: float = 1.0
    """Antenna array efficiency eta in (0, 1] (assumption: lossless, 1)."""

    def __post_init__(self) -> None:
        check_positive(
            self,
            "carrier_frequency_hz",
            "tx_power_per_uav_w",
            "bandwidth_hz",
            "path_loss_exponent",
            "los_C",
            "los_D",
            "efficiency",
        )
        _require(self.efficiency <= 1.0, "efficiency", self.efficiency, "in (0, 1]")
        for name in ("noise_psd_dbm_hz", "mu_los_db", "mu_nlos_db"):
            value = getattr(self, name)
            _require(
                isinstance(value, int | float) and math.isfinite(value),
                name,
                value,
                "a finite number",
            )

    @property
    def wavelength(self) -> float:
        """Carrier wavelength [m]."""
        return wavelength(self.carrier_frequency_hz)

    def rate_kwargs(self) -> dict[str, float]:
        """Keyword arguments of :func:`uavcb.physics.transmission_rate` (except the tensors)."""
        return {
            "bandwidth": self.bandwidth_hz,
            "carrier_frequency": self.carrier_frequency_hz,
            "noise_psd_dbm_hz": self.noise_psd_dbm_hz,
            "path_loss_exponent": self.path_loss_exponent,
            "mu_los_db": self.mu_los_db,
            "mu_nlos_db": self.mu_nlos_db,
            "C": self.los_C,
            "D": self.los_D,
        }


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """The swarm, its flight box and the BS task distribution (paper Sec. 3 and 5.1)."""

    num_uavs: int = 16
    """Number of UAVs N (>= 2)."""
    area_length_m: float = 100.0
    """Side L of the square monitor area [m]; x, y in [-L/2, L/2] (C1, C2)."""
    h_min_m: float = 100.0
    """Minimum flight altitude H_min [m] (C3)."""
    h_max_m: float = 120.0
    """Maximum flight altitude H_max [m] (C3)."""
    d_min_m: float = 0.5
    """Minimum separation between two UAVs d_min [m] (C5)."""
    bs_distance_range_m: tuple[float, float] = (1000.0, 10000.0)
    """Training BS horizontal distance from the area centre, uniform in this range [m]."""
    bs_azimuth_range_rad: tuple[float, float] = (-math.pi, math.pi)
    """Training BS azimuth around the area centre, uniform in this range [rad]."""
    uav: UAVParams = field(default_factory=UAVParams)
    """The UAV airframe and flight speeds."""
    channel: ChannelParams = field(default_factory=ChannelParams)
    """The radio link."""
    position_error_std_m: float = 0.0
    """Per-axis standard deviation of each UAV's Gaussian hover error [m] (beyond the paper;
    0 = the paper's exact positions; GNSS ~1-2 m, RTK ~2-5 cm). The training env draws it when
    the UAVs reach their targets; every deployed score reports the gain's closed-form
    expectation (:mod:`uavcb.env.hover`, :mod:`uavcb.physics.position`)."""
    position_sync: str = "open"
    """Phase synchronisation under hover errors: 'open' (phases steered from the nominal
    positions) or 'closed' (re-aligned at the BS from the true ones); see
    :mod:`uavcb.physics.position`."""

    def __post_init__(self) -> None:
        _require(
            isinstance(self.num_uavs, int)
            and not isinstance(self.num_uavs, bool)
            and self.num_uavs >= 2,
            "num_uavs",
            self.num_uavs,
            "an integer >= 2",
        )
        check_positive(self, "area_length_m", "h_min_m", "h_max_m", "d_min_m")
        _require(
            self.h_min_m <= self.h_max_m, "h_min_m", self.h_min_m, f"<= h_max_m ({self.h_max_m})"
        )
        capacity = self.lattice_capacity
        _require(
            self.num_uavs <= capacity,
            "d_min_m",
            self.d_min_m,
            f"small enough to fit num_uavs={self.num_uavs} UAVs in the flight box "
            f"(a {self.d_min_m} m lattice holds {capacity})",
        )
        check_non_negative(self, "position_error_std_m")
        check_choice(self, "position_sync", SYNC_LOOPS)
        for name in ("bs_distance_range_m", "bs_azimuth_range_rad"):
            _require(len(getattr(self, name)) == 2, name, getattr(self, name), "a (low, high) pair")
        low, high = self.bs_distance_range_m
        _require(
            0 < low <= high,
            "bs_distance_range_m",
            self.bs_distance_range_m,
            "(low, high) with 0 < low <= high",
        )
        a_low, a_high = self.bs_azimuth_range_rad
        _require(
            -2 * math.pi <= a_low <= a_high <= 2 * math.pi,
            "bs_azimuth_range_rad",
            self.bs_azimuth_range_rad,
            "(low, high) with low <= high within [-2 pi, 2 pi]",
        )

    @property
    def lattice_capacity(self) -> int:
        """UAVs that fit the flight box on a cubic lattice of pitch d_min (a feasibility bound)."""
        per_side = math.floor(self.area_length_m / self.d_min_m) + 1
        layers = math.floor((self.h_max_m - self.h_min_m) / self.d_min_m) + 1
        return per_side * per_side * layers

    @property
    def box_low(self) -> tuple[float, float, float]:
        """Lower corner of the flight box (x, y, z) [m]."""
        half = self.area_length_m / 2
        return (-half, -half, self.h_min_m)

    @property
    def box_high(self) -> tuple[float, float, float]:
        """Upper corner of the flight box (x, y, z) [m]."""
        half = self.area_length_m / 2
        return (half, half, self.h_max_m)

    @property
    def box_diagonal_m(self) -> float:
        """Space diagonal of the flight box D_box [m]."""
        return math.sqrt(2 * self.area_length_m**2 + (self.h_max_m - self.h_min_m) ** 2)

    @property
    def total_tx_power_w(self) -> float:
        """Total transmit power of the UVAA P_t = N x per-UAV power [W]."""
        return self.num_uavs * self.channel.tx_power_per_uav_w

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)
