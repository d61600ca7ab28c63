"""Calibration of evaluation missions against the paper's LAA numbers (Table III).

The paper does not give its BS positions. We place each BS at a fixed azimuth and solve for the
horizontal distance at which the LAA formation (linear, d_min spacing, uniform excitation, at the
mid altitude) achieves the paper's LAA rate: 1.020e6 bit/s for BS 1 and 1.793e7 bit/s for BS 2.
"""

from __future__ import annotations

import math

import torch
from scipy.optimize import brentq

from uavcb.baselines.geometric import linear_formation
from uavcb.env.core import Task, UVAAEnv
from uavcb.env.missions import Mission
from uavcb.scenario import Scenario

__all__ = ["PAPER_LAA_RATES_BPS", "formation_rate", "calibrate_mission"]

PAPER_LAA_RATES_BPS = (1.020e6, 1.793e7)
"""The paper's LAA rates to BS 1 and BS 2 (Table III) [bit/s]."""


def formation_rate(scenario: Scenario, formation: torch.Tensor, bs_position: torch.Tensor) -> float:
    """Rate [bit/s] of a uniformly excited ``formation [N, 3]`` toward ``bs_position [3]``."""
    env = UVAAEnv(scenario, dtype=torch.float64)
    weights = torch.ones(1, scenario.num_uavs, dtype=torch.float64)
    env.reset(task=Task(formation, weights[0], bs_position))
    actions = env.targets_to_actions(formation.unsqueeze(0), weights)
    return float(env.step(actions).info["rate_bps"][0])


def calibrate_mission(
    scenario: Scenario | None = None,
    target_rates_bps: tuple[float, ...] = PAPER_LAA_RATES_BPS,
    azimuths_rad: tuple[float, ...] = (math.pi / 4, -3 * math.pi / 4),
    start_seed: int = 2024,
    name: str = "paper-two-bs",
    search_range_m: tuple[float, float] = (200.0, 50_000.0),
) -> Mission:
    """A mission whose BSs sit where the LAA formation achieves ``target_rates_bps``.

    Raises:
        ValueError: if a target rate is not reachable within ``search_range_m``.
    """
    scenario = Scenario() if scenario is None else scenario
    if len(target_rates_bps) != len(azimuths_rad):
        raise ValueError("target_rates_bps and azimuths_rad must have the same length")
    formation = linear_formation(scenario)
    bs_positions = []
    for target, azimuth in zip(target_rates_bps, azimuths_rad, strict=True):

        def excess(distance: float, azimuth: float = azimuth, target: float = target) -> float:
            bs = torch.tensor(
                [distance * math.cos(azimuth), distance * math.sin(azimuth), 0.0],
                dtype=torch.float64,
            )
            return math.log(formation_rate(scenario, formation, bs) / target)

        low, high = search_range_m
        if excess(low) * excess(high) > 0:
            raise ValueError(
                f"target rate {target:g} bit/s is not reached between {low} m and {high} m"
            )
        distance = brentq(excess, low, high, xtol=1e-6)
        bs_positions.append(
            (round(distance * math.cos(azimuth), 3), round(distance * math.sin(azimuth), 3), 0.0)
        )
    return Mission(name=name, start_seed=start_seed, bs_positions_m=tuple(bs_positions))
