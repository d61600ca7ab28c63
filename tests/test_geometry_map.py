"""The geometry map (``uavcb reproduce geometry-map``): its pure functions (the boundary finder,
the formation shape, the neighbours of a point), the robust-reference engine it shares with the
position-error study (:mod:`uavcb.optimise.robust`), its config errors, its grid over the learning
budgets and a cut of the tiny preset's learning part (a budget column; a preference-conditioned
run deployed at its preference). The tiny preset runs end to end in ``tests/test_studies.py``."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from uavcb import evaluate
from uavcb.cli import main
from uavcb.experiments.runner import compute_study
from uavcb.experiments.study import StudyContext
from uavcb.experiments.tasks import study_task_set
from uavcb.optimise import TINY_GLOBAL_SEARCH, BatchObjective, global_search
from uavcb.optimise.robust import (
    decision_array,
    error_objective,
    robust_references,
    spread_actions,
)
from uavcb.scenario import Scenario
from uavcb.studies import geometry_map
from uavcb.studies.geometry_map import (
    GEOMETRY_MAP,
    GeometryMapConfig,
    boundary_sigma,
    formation_shape,
    plot_phase_diagram,
    point_neighbours,
)

SIGMAS = (0.0, 0.01, 0.1, 1.0)


@pytest.mark.parametrize(
    ("gains", "expected"),
    [
        ((10.0, 3.0, 0.5, 0.0), 0.01 * 10**0.8),  # log-linear between 1 cm and 10 cm
        ((10.0, 1.0, 0.5, 0.0), 0.01),  # exactly at the threshold: still pays there
        ((10.0, 0.0, 0.0, 0.0), 0.01 * 0.9),  # from sigma = 0: linear in sigma
        ((0.5, 0.2, 0.0, 0.0), 0.0),  # never pays
        ((10.0, 9.0, 8.0, 7.0), math.inf),  # pays on the whole grid
        ((10.0, 0.5, 5.0, 0.0), 0.01 * 9 / 9.5),  # the first crossing counts
    ],
)
def test_boundary_sigma(gains: tuple[float, ...], expected: float) -> None:
    assert boundary_sigma(SIGMAS, gains, 1.0) == pytest.approx(expected, rel=1e-12)


def test_formation_shape_of_two_stacked_columns() -> None:
    """Two vertical columns of two UAVs, 1 m apart every way, at lambda = 0.5 m: closest pair and
    nearest neighbour 2 lambda, extent sqrt(2) m, 2 columns, no pair below lambda / 2; moving one
    UAV to 0.2 m of another makes one sub-lambda/2 pair."""
    square = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [1.0, 0.0, 1.0]])
    shape = formation_shape(square, 0.5, 0.25)
    assert shape["min_spacing_wl"] == pytest.approx(2.0)
    assert shape["nearest_spacing_wl"] == pytest.approx(2.0)
    assert shape["extent_m"] == pytest.approx(math.sqrt(2.0))
    assert shape["extent_wl"] == pytest.approx(2 * math.sqrt(2.0))
    assert (shape["columns"], shape["sub_half_wavelength_pairs"]) == (2, 0)
    close = square.copy()
    close[3] = [0.2, 0.0, 0.0]
    shape = formation_shape(close, 0.5, 0.25)
    assert shape["sub_half_wavelength_pairs"] == 1
    assert shape["min_spacing_wl"] == pytest.approx(0.4)
    assert shape["columns"] == 2  # (0.2, 0) joins the column at x = 0, (1, 0) stays alone


def test_point_neighbours() -> None:
    """Loop-major points, sigma increasing: the sigma below and above in the loop, the same
    sigma in the other loop."""
    assert point_neighbours(3, 2) == [[1, 3], [0, 2, 4], [1, 5], [4, 0], [3, 5, 1], [4, 2]]
    assert point_neighbours(2, 1) == [[1], [0]]


def test_spread_actions_scales_about_the_centroid() -> None:
    rng = np.random.default_rng(0)
    actions = 0.45 + 0.1 * rng.random((2, 12))  # 2 tasks, N = 3, well inside the box
    spread = spread_actions(actions, (1.0, 2.0))
    assert spread.shape == (2, 2, 12)
    np.testing.assert_allclose(spread[:, 0], actions)
    formation, doubled = actions.reshape(2, 3, 4), spread[:, 1].reshape(2, 3, 4)
    centre = formation[..., :3].mean(axis=1, keepdims=True)
    np.testing.assert_allclose(doubled[..., :3] - centre, 2 * (formation[..., :3] - centre))
    np.testing.assert_allclose(doubled[..., 3], formation[..., 3])  # weights kept


def test_robust_references_are_never_worse_than_a_neighbour() -> None:
    """After the exchange each point's reference scores at least as well as the error-free one and
    every neighbour's at that point, on every task (sigma = 0 included)."""
    scenario = Scenario(num_uavs=3)
    tasks = study_task_set(scenario, 2, 5)
    error_free = decision_array(global_search(BatchObjective(tasks, scenario), TINY_GLOBAL_SEARCH))
    points = [(0.0, "open"), (0.01, "open"), (0.05, "open"), (0.01, "closed")]
    neighbours = [[1], [0, 2, 3], [1], [1]]
    robust = robust_references(
        tasks,
        scenario,
        points,
        error_free,
        TINY_GLOBAL_SEARCH,
        neighbours=neighbours,
        spreads=(2.0,),
    )
    for p, point in enumerate(points):
        objective = error_objective(tasks, scenario, point)
        mine = objective(robust[p], np.arange(2))
        assert (mine.violated_pairs == 0).all()
        for other in (error_free, *(robust[q] for q in neighbours[p])):
            assert (mine.reward >= objective(other, np.arange(2)).reward - 1e-12).all()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"sigmas_m": (0.0, 0.02, 0.01)}, "sigmas_m must increase"),
        ({"sigmas_m": (0.0, -0.01)}, "sigmas_m must be >= 2 finite numbers >= 0"),
        ({"bands_hz": (0.0,)}, "bands_hz must be frequencies > 0"),
        ({"num_uavs": (1, 16)}, "num_uavs must be integers >= 2"),
        ({"syncs": ("half",)}, "syncs must name loops of"),
        ({"spreads": (0.5,)}, "spreads must be factors >= 1"),
        ({"learn_bands_hz": (1e9,)}, "learn_bands_hz must be values of"),
        ({"learn_sigma_m": 0.03}, "learn_sigma_m must be one of"),
        ({"learn_num_uavs": 4}, "learn_num_uavs must be one of"),
        ({"pays_rate_pct": 0.0}, "pays_rate_pct must be"),
        ({"algos": ("nope",)}, "algos must name registered algorithms"),
        ({"learn_budgets": ("huge",)}, "learn_budgets must be distinct training budgets"),
        ({"learn_budgets": ("quick", "quick")}, "learn_budgets must be distinct"),
        ({"learn_budgets": ()}, "learn_budgets must be distinct"),
        ({"learn_budgets": ("tiny", "quick")}, r"\['quick'\] do not set every key"),
        ({"learn_energy_scale": 0.0}, "learn_energy_scale must be"),
    ],
)
def test_bad_config_names_the_field(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        GeometryMapConfig(**changes)  # type: ignore[arg-type]


def test_cli_bad_value_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "geometry-map", "--preset", "tiny", "sigmas_m=[0.1,0.0]"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("uavcb: error:") and "sigmas_m must increase" in error
    assert "\n" not in error


def test_phase_diagram_draws_the_boundary(tmp_path: Path) -> None:
    """Finite, infinite and zero sigma* on one panel: the figure and its CSV (the rows) are
    written."""
    bands = (433e6, 2.4e9, 5.8e9)
    rows = [
        {
            "band_hz": band,
            "num_uavs": 4,
            "sigma_m": sigma,
            "rate_gain_pct": 10.0 / (1 + 100 * sigma * band / 1e9),
            "wavelength_m": 3e8 / band,
        }
        for band in bands
        for sigma in SIGMAS
    ]
    boundary = [
        {"band_hz": band, "num_uavs": 4, "sigma_star_m": star, "wavelength_m": 3e8 / band}
        for band, star in zip(bands, (math.inf, 0.02, 0.0), strict=True)
    ]
    png, csv = plot_phase_diagram(rows, boundary, tmp_path / "phase.png", title="t")
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert len(csv.read_text().splitlines()) == len(rows) + 1


def test_grid_learns_at_every_budget_in_the_first_budgets_sweep() -> None:
    """The quick preset: the quick cells keep their names (the runs shared with earlier
    outputs), the paper cells carry the paper budget's overrides, all in ``reproduce-quick``."""
    config = GEOMETRY_MAP.config("quick")
    assert config.learn_budgets == ("quick", "paper") and "hatrpo-ucb-pc" in config.algos
    assert GEOMETRY_MAP.config("tiny").learn_budgets == ("tiny",)
    grid = GEOMETRY_MAP.grid(config)
    assert grid.sweep == "reproduce-quick"
    assert len(grid.all_cells) == 2 * len(config.algos) * config.seeds
    quick = grid.cells["hatrpo-ucb@9.15e+08@quick"]
    paper = grid.cells["hatrpo-ucb@9.15e+08@paper"]
    assert quick[0].name == "hatrpo-ucb+scenario.channel.carrier_frequency_hz=9.15e+08-s0"
    assert paper[2].name == (
        "hatrpo-ucb+epochs=2000+eval_every=20+checkpoint_every=100"
        "+scenario.channel.carrier_frequency_hz=9.15e+08-s2"
    )
    resolved = paper[0].config(Path("runs"))
    assert (resolved.epochs, resolved.eval_every, resolved.scenario.num_uavs) == (2000, 20, 16)


def test_conditioned_run_is_deployed_at_the_preference_it_is_told(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``run_decisions(..., energy_scale=s)`` decides as the run told s
    (:func:`uavcb.evaluate.at_preference`), not at its range's other points."""
    from uavcb.runs import build_config
    from uavcb.runs.config import build_learner, make_env
    from uavcb.runs.policy import DeterministicPolicy

    config = build_config("hatrpo-ucb-pc", overrides=["scenario.num_uavs=3"])
    torch.manual_seed(0)
    policy = DeterministicPolicy("pc", config, build_learner(config, make_env(config, 1, 0)))
    monkeypatch.setattr(evaluate, "load_policy", lambda run_dir: policy)
    tasks = study_task_set(config.scenario, 3, 7)

    def decided(scale: float) -> np.ndarray:
        return evaluate.run_decisions(
            "pc", Path("pc"), config.scenario, tasks, 1, energy_scale=scale
        ).decided

    told = evaluate.at_preference(policy, 0.25).absolute_actions(tasks).numpy()
    np.testing.assert_array_equal(decided(0.25), told)
    assert not np.array_equal(decided(0.25), decided(4.0))


def test_tiny_learning_has_a_budget_column_and_tells_the_preference(
    tiny_context: StudyContext, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A cut of the tiny preset (its learning point only): one row per learner and budget with
    the budget named (none for the reference), every run deployed at ``learn_energy_scale``."""
    told: list[Any] = []
    real = geometry_map.run_decisions

    def spy(*args: Any, **kwargs: Any) -> evaluate.MethodDecisions:
        told.append(kwargs.get("energy_scale"))
        return real(*args, **kwargs)

    monkeypatch.setattr(geometry_map, "run_decisions", spy)
    config = dataclasses.replace(
        GEOMETRY_MAP.config("tiny"),
        bands_hz=(433e6,),
        num_uavs=(3,),
        sigmas_m=(0.0, 0.01),
        learn_energy_scale=2.0,
    )
    result = compute_study(GEOMETRY_MAP, config, tiny_context)
    methods = [(row["method"], row["budget"]) for row in result.learning]
    assert methods == [
        ("HATRPO-UCB", "tiny"),
        ("HATRPO-UCB-D", "tiny"),
        ("HATRPO-UCB-PC", "tiny"),
        ("global (robust)", ""),
    ]
    assert told == [2.0] * len(config.algos) * config.seeds
    assert all(
        "tiny budget" in str(row["panel"])
        for row in result.learned_formations
        if "HATRPO" in str(row["panel"])
    )
