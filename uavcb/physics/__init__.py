"""Pure, batched physics of UAV collaborative beamforming (paper Sec. 3).

Every function accepts torch tensors with any leading batch shape, float32 or float64, on any
device, and returns tensors of that batch shape. Parameters are plain floats with paper defaults.
"""

from uavcb.physics.array import (
    array_factor,
    array_gain,
    array_power_integral,
    direction_to,
    directivity,
    directivity_quadrature,
    pairwise_distances,
    steering_phases,
    unit_vector,
)
from uavcb.physics.channel import (
    SPEED_OF_LIGHT,
    channel_power_gain,
    db_to_linear,
    elevation_angle_deg,
    los_probability,
    noise_power,
    transmission_rate,
    wavelength,
)
from uavcb.physics.energy import (
    GRAVITY,
    FlightCost,
    RotorParams,
    climb_power,
    descent_power,
    flight_energy,
    max_endurance_speed,
    max_range_speed,
    propulsion_power,
)
from uavcb.physics.sync import expected_coherent_power, mean_resultant_length, sample_von_mises

__all__ = [
    "GRAVITY",
    "SPEED_OF_LIGHT",
    "FlightCost",
    "RotorParams",
    "array_factor",
    "array_gain",
    "array_power_integral",
    "channel_power_gain",
    "climb_power",
    "db_to_linear",
    "descent_power",
    "direction_to",
    "directivity",
    "directivity_quadrature",
    "pairwise_distances",
    "elevation_angle_deg",
    "expected_coherent_power",
    "flight_energy",
    "los_probability",
    "max_endurance_speed",
    "max_range_speed",
    "mean_resultant_length",
    "noise_power",
    "propulsion_power",
    "sample_von_mises",
    "steering_phases",
    "transmission_rate",
    "unit_vector",
    "wavelength",
]
