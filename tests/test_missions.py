"""The calibrated two-BS mission preset, mission chaining and the geometric formations."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from uavcb.baselines.calibration import PAPER_LAA_RATES_BPS, calibrate_mission, formation_rate
from uavcb.baselines.geometric import (
    assign_slots,
    grid_shape,
    linear_formation,
    rectangular_formation,
)
from uavcb.env import PAPER_MISSION, UVAAEnv, run_mission
from uavcb.evaluate import evaluate_formation
from uavcb.physics import flight_energy, pairwise_distances
from uavcb.scenario import Scenario

F64 = torch.float64


def test_preset_is_what_the_calibration_derives() -> None:
    derived = calibrate_mission()
    for preset_bs, derived_bs in zip(
        PAPER_MISSION.bs_positions_m, derived.bs_positions_m, strict=True
    ):
        assert preset_bs == pytest.approx(derived_bs, abs=1e-2)
    assert PAPER_MISSION.start_seed == derived.start_seed


def test_laa_reproduces_the_paper_rates_on_the_preset() -> None:
    scenario = Scenario()
    formation = linear_formation(scenario)
    for bs, target in zip(PAPER_MISSION.bs_positions_m, PAPER_LAA_RATES_BPS, strict=True):
        rate = formation_rate(scenario, formation, torch.tensor(bs, dtype=F64))
        assert rate == pytest.approx(target, rel=1e-6)
    distances = [math.hypot(x, y) for x, y, _ in PAPER_MISSION.bs_positions_m]
    assert 9000 < distances[0] < 9600 and 1400 < distances[1] < 1800


def test_laa_mission_keeps_its_formation_for_the_second_bs() -> None:
    legs = evaluate_formation("laa")
    assert legs[0]["rate_bps"] == pytest.approx(1.020e6, rel=1e-3)
    assert legs[1]["rate_bps"] == pytest.approx(1.793e7, rel=1e-3)
    assert legs[0]["energy_j"] > 0 and legs[1]["energy_j"] == pytest.approx(0.0, abs=1e-6)
    assert legs[0]["violated_pairs"] == 0 and legs[1]["violated_pairs"] == 0


def test_unreachable_target_rate_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="not reached"):
        calibrate_mission(target_rates_bps=(1e12,), azimuths_rad=(0.0,))


def test_mission_legs_chain() -> None:
    env = UVAAEnv(dtype=F64, num_envs=2, seed=0)
    generator = torch.Generator().manual_seed(0)
    starts = []

    def act(observation):
        starts.append(env.task.start_positions.clone())
        return torch.rand(2, env.num_agents, 4, generator=generator, dtype=F64)

    infos = run_mission(env, act, PAPER_MISSION)
    assert len(infos) == 2
    torch.testing.assert_close(starts[1], infos[0]["position_m"])
    start0, _ = PAPER_MISSION.start(env)
    torch.testing.assert_close(starts[0][0], start0)
    leg2 = flight_energy(
        infos[0]["position_m"], infos[1]["position_m"], **env.scenario.uav.flight_kwargs()
    ).energy_j
    torch.testing.assert_close(infos[1]["energy_j"], leg2)


@pytest.mark.parametrize("num_uavs", [2, 6, 12, 16, 17])
def test_formations_respect_d_min_and_the_box(num_uavs: int) -> None:
    scenario = Scenario(num_uavs=num_uavs)
    for formation in (linear_formation(scenario), rectangular_formation(scenario)):
        assert formation.shape == (num_uavs, 3)
        distances = pairwise_distances(formation)
        off = ~torch.eye(num_uavs, dtype=torch.bool)
        assert float(distances[off].min()) >= scenario.d_min_m - 1e-9
        low, high = (
            torch.tensor(scenario.box_low, dtype=F64),
            torch.tensor(scenario.box_high, dtype=F64),
        )
        assert bool(((formation >= low) & (formation <= high)).all())
        torch.testing.assert_close(formation[:, :2].mean(0), torch.zeros(2, dtype=F64))


def test_grid_shape_is_most_square() -> None:
    assert grid_shape(16) == (4, 4)
    assert grid_shape(12) == (3, 4)
    assert grid_shape(17) == (1, 17)
    assert grid_shape(2) == (1, 2)


def test_formation_options_are_validated() -> None:
    scenario = Scenario()
    with pytest.raises(ValueError, match="spacing_m"):
        linear_formation(scenario, spacing_m=0.1)
    with pytest.raises(ValueError, match="altitude_m"):
        linear_formation(scenario, altitude_m=90.0)
    with pytest.raises(ValueError, match="spacing_m"):
        linear_formation(scenario, spacing_m=10.0)  # 15 x 10 m > 100 m area


def test_hungarian_assignment_is_optimal_by_brute_force() -> None:
    scenario = Scenario(num_uavs=5)
    generator = torch.Generator().manual_seed(4)
    start = UVAAEnv(scenario, dtype=F64, seed=3).sample_positions(1)[0]
    slots = linear_formation(scenario) + torch.rand(5, 3, generator=generator, dtype=F64)
    flight = scenario.uav.flight_kwargs()
    assigned = assign_slots(start, slots, **flight)
    best = min(
        float(flight_energy(start, slots[list(p)], **flight).energy_j.sum())
        for p in itertools.permutations(range(5))
    )
    assert float(flight_energy(start, assigned, **flight).energy_j.sum()) == pytest.approx(
        best, rel=1e-12
    )


def test_laa_at_half_wavelength_has_directivity_n() -> None:
    from uavcb.physics import array_gain

    scenario = Scenario(d_min_m=0.05)
    half_wavelength = scenario.channel.wavelength / 2
    formation = linear_formation(scenario, spacing_m=half_wavelength)
    weights = torch.ones(16, dtype=F64)
    for theta, phi in ((0.3, 0.2), (1.9, -2.5), (math.pi / 2, 0.0)):
        gain = array_gain(
            formation,
            weights,
            torch.tensor(theta, dtype=F64),
            torch.tensor(phi, dtype=F64),
            scenario.channel.wavelength,
        )
        assert float(gain) == pytest.approx(16.0, rel=1e-9)


def test_baselines_are_registry_entries_evaluated_like_learners() -> None:
    from uavcb.evaluate import evaluate_run

    report = evaluate_run("raa", write=False)
    assert report["algo"] == "raa" and len(report["legs"]) == 2
    assert report["legs"][1]["energy_j"] == pytest.approx(0.0, abs=1e-6)
    assert report["task_set"]["eval/violations"] == 0.0
    from uavcb.runs import baseline_config

    with pytest.raises(ValueError, match="baseline"):
        baseline_config("hatrpo-ucb")


def test_mission_start_does_not_depend_on_dtype() -> None:
    start64, _ = PAPER_MISSION.start(UVAAEnv(dtype=F64))
    start32, _ = PAPER_MISSION.start(UVAAEnv(dtype=torch.float32))
    torch.testing.assert_close(start32.double(), start64, rtol=0, atol=1e-5)
