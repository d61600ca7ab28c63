"""Scenario dataclasses: paper defaults and validation messages that name the field."""

from __future__ import annotations

import dataclasses
import inspect
import math

import pytest
import torch

from uavcb.physics import flight_energy, max_endurance_speed, transmission_rate, wavelength
from uavcb.scenario import ChannelParams, Scenario, UAVParams


def test_paper_defaults() -> None:
    scenario = Scenario()
    assert scenario.num_uavs == 16
    assert scenario.area_length_m == 100.0
    assert (scenario.h_min_m, scenario.h_max_m) == (100.0, 120.0)
    assert scenario.d_min_m == 0.5
    assert scenario.uav.mass_kg == 2.0
    assert scenario.uav.vertical_model == "heuristic"
    channel = scenario.channel
    assert channel.tx_power_per_uav_w == 0.1
    assert channel.carrier_frequency_hz == 2.4e9
    assert channel.noise_psd_dbm_hz == -157.0
    assert channel.bandwidth_hz == 10e6
    assert channel.efficiency == 1.0
    assert (channel.path_loss_exponent, channel.mu_los_db, channel.mu_nlos_db) == (2.0, 3.0, 23.0)
    assert (channel.los_C, channel.los_D) == (10.0, 0.6)
    assert scenario.bs_distance_range_m == (1000.0, 10000.0)


def test_derived_quantities() -> None:
    scenario = Scenario()
    assert scenario.total_tx_power_w == pytest.approx(1.6, rel=1e-12)
    assert scenario.channel.wavelength == pytest.approx(wavelength(2.4e9), rel=1e-15)
    assert scenario.box_low == (-50.0, -50.0, 100.0)
    assert scenario.box_high == (50.0, 50.0, 120.0)
    assert scenario.box_diagonal_m == pytest.approx(math.sqrt(100**2 + 100**2 + 20**2), rel=1e-12)
    assert scenario.uav.max_endurance_speed == pytest.approx(10.214, rel=1e-3)


def test_kwargs_feed_the_physics_functions() -> None:
    uav = UAVParams(mass_kg=3.0, horizontal_speed=12.0)
    start = torch.tensor([0.0, 0.0, 100.0], dtype=torch.float64)
    end = torch.tensor([30.0, 40.0, 110.0], dtype=torch.float64)
    via_params = flight_energy(start, end, **uav.flight_kwargs())
    direct = flight_energy(start, end, mass_kg=3.0, horizontal_speed=12.0)
    assert float(via_params.energy_j) == pytest.approx(float(direct.energy_j), rel=1e-12)
    assert float(via_params.time_s) == pytest.approx(
        50.0 / 12.0 + 10.0 / max_endurance_speed(), rel=1e-9
    )
    rate_kwargs = ChannelParams().rate_kwargs()
    assert set(rate_kwargs) <= set(inspect.signature(transmission_rate).parameters)
    one = torch.ones(1, dtype=torch.float64)
    rate = transmission_rate(1000.0 * one, 6.0 * one, 1.6 * one, **rate_kwargs)
    assert float(rate) == pytest.approx(
        float(transmission_rate(1000.0 * one, 6.0 * one, 1.6 * one, 10e6)), rel=1e-12
    )


def test_frozen_and_with_revalidates() -> None:
    scenario = Scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.num_uavs = 4  # type: ignore[misc]
    assert scenario.with_(num_uavs=4).num_uavs == 4
    with pytest.raises(ValueError, match="num_uavs"):
        scenario.with_(num_uavs=1)


@pytest.mark.parametrize(
    ("build", "field_name", "value_text"),
    [
        (lambda: Scenario(num_uavs=1), "num_uavs", "1"),
        (lambda: Scenario(num_uavs=2.5), "num_uavs", "2.5"),
        (lambda: Scenario(num_uavs=True), "num_uavs", "True"),
        (lambda: Scenario(h_min_m=130.0), "h_min_m", "130.0"),
        (lambda: Scenario(area_length_m=-100.0), "area_length_m", "-100.0"),
        (lambda: Scenario(d_min_m=60.0), "d_min_m", "60.0"),
        (lambda: Scenario(d_min_m=0.0), "d_min_m", "0.0"),
        (lambda: Scenario(bs_distance_range_m=(5000.0, 1000.0)), "bs_distance_range_m", "5000"),
        (lambda: UAVParams(mass_kg=-1), "mass_kg", "-1"),
        (lambda: UAVParams(horizontal_speed=0.0), "horizontal_speed", "0.0"),
        (lambda: UAVParams(vertical_model="bogus"), "vertical_model", "bogus"),
        (lambda: ChannelParams(bandwidth_hz=-1e6), "bandwidth_hz", "-1000000.0"),
        (lambda: ChannelParams(efficiency=1.5), "efficiency", "1.5"),
        (lambda: ChannelParams(noise_psd_dbm_hz=math.nan), "noise_psd_dbm_hz", "nan"),
    ],
)
def test_invalid_values_name_the_field(build, field_name: str, value_text: str) -> None:
    with pytest.raises(ValueError, match=field_name) as caught:
        build()
    message = str(caught.value)
    assert value_text in message
    assert "\n" not in message  # one line


def test_d_min_bound_is_tight_for_a_flat_4x4_swarm() -> None:
    # 16 points in a square: the 4 x 4 grid (pitch L / 3) is the optimal packing, so 33 m fits
    # and 34 m cannot.
    assert Scenario(d_min_m=33.0).num_uavs == 16
    with pytest.raises(ValueError, match="d_min_m"):
        Scenario(num_uavs=16, h_min_m=100.0, h_max_m=100.0, d_min_m=34.0)
