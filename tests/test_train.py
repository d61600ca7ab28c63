"""The training loop (``uavcb.runs``) and the evaluation protocol (``uavcb.evaluate``), tiny runs.

A tiny run is N = 3 UAVs, 32 tasks per epoch, 8-unit networks: about 0.1 s an epoch on one core.
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from uavcb.algos.base import Rollout
from uavcb.algos.hatrpo import HATRPO
from uavcb.env.missions import PAPER_MISSION
from uavcb.evaluate import decision_latency_ms, evaluate_formation, evaluate_run
from uavcb.runs import (
    ConfigError,
    TrainConfig,
    build_config,
    config_to_yaml,
    load_config,
    load_learner,
    load_policy,
    train,
)
from uavcb.runs.loop import RESUMABLE_CHANGES
from uavcb.scenario import Scenario
from uavcb.validation import InputError

TINY = ["scenario.num_uavs=3", "tasks_per_epoch=32", "eval_tasks=32", "learner.hidden_sizes=[8,8]"]
"""Overrides of a tiny run."""

NON_DETERMINISTIC = ("timers/", "train/episodes_per_s")
"""Metric columns that measure wall time."""


class _Interrupted(Exception):
    """Stands for a crash or Ctrl-C in the middle of training."""


def _config(runs_dir: Path, name: str = "tiny", *extra: str) -> TrainConfig:
    return build_config(
        "hatrpo-ucb",
        None,
        [
            f"runs_dir={runs_dir}",
            f"name={name}",
            "epochs=6",
            "eval_every=4",
            "checkpoint_every=2",
            *TINY,
            *extra,
        ],
    )


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def _deterministic(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [
        {key: value for key, value in row.items() if not key.startswith(NON_DETERMINISTIC)}
        for row in rows
    ]


def _snapshot(directory: Path) -> dict[str, tuple[bytes, int]]:
    """Bytes and modification time of every file under ``directory``."""
    return {
        str(path.relative_to(directory)): (path.read_bytes(), path.stat().st_mtime_ns)
        for path in sorted(directory.rglob("*"))
        if path.is_file()
    }


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tiny run (read-only for tests: copy it before changing it)."""
    return train(_config(tmp_path_factory.mktemp("runs")), progress=False)


@pytest.fixture
def run_copy(finished_run: Path, tmp_path: Path) -> Path:
    """A private copy of :func:`finished_run`, in its own runs directory."""
    return Path(shutil.copytree(finished_run, tmp_path / finished_run.name))


# ----------------------------------------------------------------------------- run directory
def test_run_directory_layout(finished_run: Path) -> None:
    config = load_config(finished_run / "config.yaml")
    assert config == _config(finished_run.parent)
    assert config_to_yaml(config) == (finished_run / "config.yaml").read_text()

    meta = json.loads((finished_run / "meta.json").read_text())
    assert {"seed", "version", "git_commit"} <= meta.keys()
    assert meta["seed"] == 0 and meta["version"]

    rows = _rows(finished_run)
    assert [int(row["epoch"]) for row in rows] == list(range(6))
    eval_columns = ("eval/reward", "eval/rate_bps", "eval/energy_j")
    for row in rows:
        epoch = int(row["epoch"])
        evaluated = epoch % 4 == 0 or epoch == 5  # eval_every and the last epoch
        for column in eval_columns:
            assert math.isfinite(float(row[column])) == evaluated, (epoch, column)
        for column in (
            "train/reward",
            "train/episodes_per_s",
            "losses/value_loss",
            "losses/actor_kl",
            "timers/update_s",
        ):
            assert math.isfinite(float(row[column])), (epoch, column)
    assert float(rows[-1]["eval/rate_bps"]) > 0 and float(rows[-1]["eval/energy_j"]) > 0

    assert list((finished_run / "tb").glob("events.out.tfevents*"))
    checkpoint = torch.load(finished_run / "checkpoints" / "latest.pt", weights_only=False)
    assert checkpoint["epoch"] == 6
    assert not list((finished_run / "checkpoints").glob("epoch_*.pt"))  # keep_checkpoints off

    summary = json.loads((finished_run / "summary.json").read_text())
    assert {"initial_eval", "final_eval"} <= summary.keys()
    for column in eval_columns:
        assert summary["final_eval"][column] == pytest.approx(float(rows[-1][column]), rel=1e-6)
        assert math.isfinite(summary["initial_eval"][column])


def test_existing_run_is_never_overwritten_without_force(run_copy: Path) -> None:
    before = _snapshot(run_copy)
    with pytest.raises(FileExistsError, match="--force"):
        train(_config(run_copy.parent, "tiny", "seed=1"), progress=False)
    assert _snapshot(run_copy) == before

    (run_copy / "stray.txt").write_text("left over")
    train(_config(run_copy.parent, "tiny", "seed=1"), force=True, progress=False)
    assert not (run_copy / "stray.txt").exists()
    assert load_config(run_copy / "config.yaml").seed == 1
    assert json.loads((run_copy / "meta.json").read_text())["seed"] == 1
    assert len(_rows(run_copy)) == 6


@pytest.mark.parametrize("interrupted_at", [4, 5], ids=["at_checkpoint", "after_checkpoint"])
def test_resume_reproduces_an_uninterrupted_run(
    finished_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, interrupted_at: int
) -> None:
    config = _config(tmp_path)
    original_update = HATRPO.update_runs
    calls = {"n": 0}

    def failing_update(self: HATRPO, rollout: Rollout) -> list[dict[str, float]]:
        if calls["n"] == interrupted_at:
            raise _Interrupted  # the update of epoch `interrupted_at` never finishes
        calls["n"] += 1
        return original_update(self, rollout)

    monkeypatch.setattr(HATRPO, "update_runs", failing_update)
    with pytest.raises(_Interrupted):
        train(config, progress=False)
    # Epochs before the interruption are logged; the checkpoint is every 2 epochs.
    assert len(_rows(config.run_dir)) == interrupted_at
    assert (
        torch.load(config.run_dir / "checkpoints" / "latest.pt", weights_only=False)["epoch"] == 4
    )
    assert not (config.run_dir / "summary.json").exists()
    monkeypatch.setattr(HATRPO, "update_runs", original_update)

    train(config, resume=True, progress=False)
    resumed, straight = _rows(config.run_dir), _rows(finished_run)
    assert len(resumed) == 6
    assert _deterministic(resumed) == _deterministic(straight)  # bit-identical CSV text
    summary = json.loads((config.run_dir / "summary.json").read_text())
    reference = json.loads((finished_run / "summary.json").read_text())
    assert summary["initial_eval"] == reference["initial_eval"]
    assert summary["final_eval"] == reference["final_eval"]


def test_resume_applies_a_larger_epoch_budget(finished_run: Path, run_copy: Path) -> None:
    """``resume`` with ``epochs=8`` continues the finished 6-epoch run to epoch 8: the first six
    metric rows are kept bit-identical and the checkpoint records epoch 8 and the new budget."""
    longer = _config(run_copy.parent, "tiny", "epochs=8")
    train(longer, resume=True, progress=False)
    rows = _rows(run_copy)
    assert [int(row["epoch"]) for row in rows] == list(range(8))
    assert _deterministic(rows[:6]) == _deterministic(_rows(finished_run))
    assert math.isfinite(float(rows[-1]["eval/rate_bps"]))  # the last epoch is evaluated
    checkpoint = torch.load(run_copy / "checkpoints" / "latest.pt", weights_only=False)
    assert checkpoint["epoch"] == 8
    assert "epochs: 8" in checkpoint["config"].splitlines()


@pytest.mark.parametrize(
    ("override", "named"),
    [("learner.max_kl=0.02", "learner.max_kl"), ("scenario.num_uavs=4", "scenario.num_uavs")],
)
def test_resume_refuses_changes_to_what_the_run_learns(
    run_copy: Path, override: str, named: str
) -> None:
    """A resumed run is one experiment: a changed hyperparameter or scenario is a ConfigError
    naming the key, and nothing in the run directory changes."""
    before = _snapshot(run_copy)
    with pytest.raises(ConfigError, match=re.escape(named)) as raised:
        train(_config(run_copy.parent, "tiny", override, "epochs=8"), resume=True, progress=False)
    assert "\n" not in str(raised.value)
    assert "epochs" not in str(raised.value).split(";")[0]  # epochs may change: not refused
    assert _snapshot(run_copy) == before


def test_resumable_changes_are_the_budget_and_the_bookkeeping() -> None:
    assert set(RESUMABLE_CHANGES) == {
        "name",
        "runs_dir",
        "epochs",
        "eval_every",
        "checkpoint_every",
        "keep_checkpoints",
        "num_threads",
    }


def test_resume_of_a_finished_run_keeps_its_summary(finished_run: Path, run_copy: Path) -> None:
    """BUG: resuming a finished run runs zero epochs and rewrites summary.json with
    ``final_eval = {}`` (``last_eval`` is only set inside the epoch loop)."""
    train(_config(run_copy.parent), resume=True, progress=False)
    summary = json.loads((run_copy / "summary.json").read_text())
    reference = json.loads((finished_run / "summary.json").read_text())
    assert summary["final_eval"] == reference["final_eval"]


def test_resume_without_checkpoint_fails(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        train(_config(tmp_path), resume=True, progress=False)
    assert not (tmp_path / "tiny").exists()


@pytest.mark.parametrize("damage", ["garbage", "truncated"])
def test_corrupt_checkpoint_raises_input_error_and_keeps_the_run(
    run_copy: Path, damage: str
) -> None:
    """A damaged checkpoint is bad input (InputError, a ValueError, naming the file) for every
    reader, and no reader changes the run."""
    checkpoint = run_copy / "checkpoints" / "latest.pt"
    data = checkpoint.read_bytes()
    checkpoint.write_bytes(
        b"\x00not a checkpoint\xff" * 64 if damage == "garbage" else data[: len(data) // 2]
    )
    before = _snapshot(run_copy)
    with pytest.raises(InputError, match="latest.pt"):
        train(_config(run_copy.parent), resume=True, progress=False)
    assert _snapshot(run_copy) == before
    with pytest.raises(InputError, match="latest.pt"):
        load_learner(run_copy)
    with pytest.raises(InputError, match="latest.pt"):
        evaluate_run(run_copy)
    assert _snapshot(run_copy) == before


@pytest.mark.parametrize(
    "text", ["epochs: [unclosed\n", "- just\n- a list\n", "algo: no-such-algo\n"]
)
def test_corrupt_config_yaml_is_one_config_error_naming_the_file(run_copy: Path, text: str) -> None:
    path = run_copy / "config.yaml"
    path.write_text(text)
    for read in (lambda: load_config(path), lambda: load_learner(run_copy)):
        with pytest.raises(ConfigError, match=re.escape(str(path))) as raised:
            read()
        assert "\n" not in str(raised.value)


def test_config_of_an_older_version_loads_with_renamed_keys(
    finished_run: Path, run_copy: Path
) -> None:
    """A ``config.yaml`` of version 0.1.0 names ``scenario.channel.carrier_frequency``; it
    loads as ``carrier_frequency_hz`` (with its value), and the run still evaluates."""
    path = run_copy / "config.yaml"
    text = path.read_text()
    assert text.count("carrier_frequency_hz: 2400000000.0") == 1
    path.write_text(text.replace("carrier_frequency_hz: 2400000000.0", "carrier_frequency: 2.5e9"))
    config = load_config(path)
    assert config.scenario.channel.carrier_frequency_hz == 2.5e9
    assert config == replace(
        _config(finished_run.parent),
        scenario=replace(
            config.scenario, channel=replace(config.scenario.channel, carrier_frequency_hz=2.5e9)
        ),
    )
    assert load_learner(run_copy)[0] == config


def test_a_config_saved_before_a_key_existed_loads_with_the_behaviour_it_ran_with(
    tmp_path: Path,
) -> None:
    """HATRPO-UCB-D's registry sets ``env.weight_exponent = 3``; a run saved before the key
    existed ran with I = w, so it loads with 1 (not the registry's 3), and a sweep would not
    mistake it for a run of today's entry. A run that saved the key keeps it."""
    config = build_config("hatrpo-ucb-d", None, ["scenario.num_uavs=3", f"runs_dir={tmp_path}"])
    assert config.env.weight_exponent == 3.0
    path = tmp_path / "config.yaml"
    path.write_text(config_to_yaml(config))
    assert load_config(path) == config
    text = path.read_text()
    assert text.count("weight_exponent: 3.0") == 1
    path.write_text(text.replace("  weight_exponent: 3.0\n", ""))
    older = load_config(path)
    assert older.env.weight_exponent == 1.0
    assert older == replace(config, env=replace(config.env, weight_exponent=1.0))


def test_load_learner_restores_the_trained_policy(finished_run: Path) -> None:
    config, learner = load_learner(finished_run)
    checkpoint = torch.load(finished_run / "checkpoints" / "latest.pt", weights_only=False)
    for name, tensor in checkpoint["learner"]["actor"].items():
        assert torch.equal(learner.actor.state_dict()[name], tensor)
    assert config.scenario.num_uavs == 3


def test_load_learner_rejects_a_non_run_directory(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a run directory"):
        load_learner(tmp_path)


# ----------------------------------------------------------------------------- build_config
@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        (["learner.max_kll=0.01"], "max_kll"),
        (["epochs=abc"], "epochs"),
        (["learner.hidden_sizes=abc"], "hidden_sizes"),
        (["epochs"], "key=value"),
        (["algo=hatrpo"], "--algo"),
    ],
)
def test_build_config_rejects_bad_keys_and_types(overrides: list[str], named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        build_config("hatrpo-ucb", None, overrides)


@pytest.mark.parametrize(
    ("overrides", "named"),
    [
        (["scenario.num_uavs=1"], "num_uavs"),
        (["scenario.h_min_m=150"], "h_min_m"),
        (["learner.max_kl=0"], "max_kl"),
        (["epochs=0"], "epochs"),
        (["dtype=float16"], "dtype"),
    ],
)
def test_build_config_rejects_invalid_values(overrides: list[str], named: str) -> None:
    with pytest.raises(ValueError, match=named):
        build_config("hatrpo-ucb", None, overrides)


def test_build_config_reports_invalid_values_as_config_error() -> None:
    """BUG (contract): ``build_config`` documents ConfigError for a bad value, but a value the
    dataclasses' ``__post_init__`` rejects escapes ``_to_config`` as a plain ValueError."""
    for overrides in (["scenario.num_uavs=1"], ["scenario.h_min_m=150"], ["learner.max_kl=0"]):
        with pytest.raises(ConfigError):
            build_config("hatrpo-ucb", None, overrides)


def test_build_config_rejects_unknown_algorithm_and_preset() -> None:
    with pytest.raises(ConfigError, match="ppo"):
        build_config("ppo")
    with pytest.raises(ConfigError, match="fast"):
        build_config("hatrpo-ucb", "fast")


def test_presets_and_algorithm_entries() -> None:
    quick = build_config("hatrpo-ucb", "quick")
    assert (quick.epochs, quick.eval_every, quick.checkpoint_every) == (200, 10, 50)
    assert build_config("hatrpo-ucb", "paper").epochs == 2000
    assert build_config("hatrpo-ucb", "quick", ["epochs=5"]).epochs == 5  # overrides win
    ucb, plain = build_config("hatrpo-ucb"), build_config("hatrpo")
    assert ucb.learner.policy == "beta" and plain.learner.policy == "gaussian"
    assert ucb.env.global_state == "agent_specific" and plain.env.global_state == "ep"
    assert ucb.env.observation == plain.env.observation == "enhanced"


# ----------------------------------------------------------------------------- evaluation
def test_evaluate_run_reports_mission_task_set_and_latency(run_copy: Path) -> None:
    report = evaluate_run(run_copy)
    assert report["algo"] == "hatrpo-ucb" and report["mission"] == PAPER_MISSION.name
    assert len(report["legs"]) == len(PAPER_MISSION.bs_positions_m) == 2
    assert [leg["leg"] for leg in report["legs"]] == [1, 2]
    for leg in report["legs"]:
        assert leg["rate_bps"] > 0 and leg["energy_j"] >= 0 and leg["gain"] > 0
    # The task set is the run's own evaluation set: the final evaluation's decisions again,
    # deployed through the safety layer (no violation left; unchanged where there was none).
    final = json.loads((run_copy / "summary.json").read_text())["final_eval"]
    task_set = report["task_set"]
    assert set(final) < set(task_set) and task_set["eval/violations"] == 0
    assert task_set["eval/violations_decided"] == pytest.approx(final["eval/violations"])
    if final["eval/violations"] == 0:
        for key, value in final.items():
            assert task_set[key] == pytest.approx(value, rel=1e-6, abs=1e-9)
    assert report["latency_ms_single_task"] > 0 and report["latency_ms_per_task_batched"] > 0
    assert set(report["references"]) == {"laa", "stay"}
    assert all(len(legs) == 2 for legs in report["references"].values())
    assert json.loads((run_copy / "evaluation.json").read_text())["legs"] == report["legs"]


def test_load_policy_acts_deterministically_in_the_runs_own_env(finished_run: Path) -> None:
    policy = load_policy(finished_run)
    assert (policy.name, policy.algo) == (str(finished_run), "hatrpo-ucb")
    assert policy.config == load_config(finished_run / "config.yaml")
    env = policy.make_env(5, seed=3)
    assert (env.num_envs, env.num_agents) == (5, 3)
    observation = env.reset()
    actions = policy(observation)
    assert actions.shape == (5, 3, 4)
    assert float(actions.min()) >= 0.0 and float(actions.max()) <= 1.0
    assert torch.equal(actions, policy(observation))  # deterministic
    expected = policy.learner.act(observation.obs, observation.state, deterministic=True)
    assert torch.equal(actions, expected.actions)
    latency = decision_latency_ms(policy, env, repeats=3)
    assert latency["latency_ms_single_task"] > 0 and latency["latency_ms_per_task_batched"] > 0
    with pytest.raises(InputError, match="scenario"):
        load_policy(finished_run, scenario=Scenario(num_uavs=3))
    with pytest.raises(InputError, match="run directory"):
        load_policy(finished_run / "missing")


def test_load_policy_of_a_fixed_formation() -> None:
    policy = load_policy("LAA", scenario=Scenario(num_uavs=4), dtype="float64")
    assert (policy.name, policy.algo) == ("laa", "laa")
    env = policy.make_env(2, seed=0)
    assert env.dtype == torch.float64 and env.num_agents == 4
    observation = env.reset()
    actions = policy(observation)
    assert actions.shape == (2, 4, 4) and torch.equal(actions, policy(observation))
    with pytest.raises(InputError, match="baseline must be one of|run directory"):
        load_policy("hexagon")


def test_laa_reference_reproduces_the_calibrated_paper_rates() -> None:
    legs = evaluate_formation("laa")  # paper scenario, N = 16
    assert legs[0]["rate_bps"] == pytest.approx(1.020e6, rel=1e-3)
    assert legs[1]["rate_bps"] == pytest.approx(1.793e7, rel=1e-3)
    assert legs[1]["energy_j"] == 0.0  # the formation is kept for leg 2
    assert legs[0]["energy_j"] > 0


def test_laa_reference_respects_d_min() -> None:
    """The LAA slots are exactly d_min apart; after the action round trip (position -> [0, 1]
    action -> position) a pair lands ~1e-14 m under d_min, which must not count as a violation."""
    for leg in evaluate_formation("laa"):
        assert leg["min_distance_m"] == pytest.approx(0.5, rel=1e-9)
        assert leg["violated_pairs"] == 0.0


@pytest.mark.parametrize(
    ("override", "section_key", "suggestion"),
    [
        (
            "scenario.carrier_frequency_hz=915e6",
            "position_sync",
            "scenario.channel.carrier_frequency_hz",
        ),
        ("learner.critc_lr=0.1", "critic_epochs", "learner.critic_lr"),
    ],
)
def test_an_unknown_key_names_its_section_and_the_closest_key(
    override: str, section_key: str, suggestion: str
) -> None:
    with pytest.raises(ConfigError) as raised:
        build_config("hatrpo-ucb", None, [override])
    message = str(raised.value)
    assert "\n" not in message and override.split("=")[0] in message
    assert section_key in message.split("valid keys here: ")[1]  # the section's keys
    assert message.endswith(f"did you mean {suggestion}?")


def test_a_range_that_is_not_a_pair_names_its_key() -> None:
    with pytest.raises(ConfigError, match=r"bs_distance_range_m must be a \(low, high\) pair"):
        build_config("hatrpo-ucb", None, ["scenario.bs_distance_range_m=[3000]"])
