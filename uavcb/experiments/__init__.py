"""Experiments: one module per paper figure or table, each a pure function of a scenario.

``physics_figures`` — the two figures of the system model (paper Sec. 3): rate versus BS
distance (Fig. 3, ``fig:R``) and propulsion power versus speed (Fig. 2, ``fig:E_vs_v``).
"""

from uavcb.experiments.physics_figures import (
    PowerSpeed,
    RateDistance,
    power_vs_speed,
    rate_vs_distance,
)

__all__ = ["PowerSpeed", "RateDistance", "power_vs_speed", "rate_vs_distance"]
