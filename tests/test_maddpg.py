"""MADDPG learner (``uavcb.algos.maddpg``) and its replay buffer (``uavcb.algos.replay``).

The maths is checked against independent computations: hand-made tensors for the TD target,
deep copies of the networks for the soft update, the centralised critic input and the actor's
gradient, and a float64 learner restored from a checkpoint for exact resume.
"""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path

import pytest
import torch

from uavcb.algos.base import EnvSpec, Rollout, collect_rollout
from uavcb.algos.maddpg import MADDPG, MADDPGConfig, soft_update, td_target
from uavcb.algos.replay import ReplayBuffer
from uavcb.env.core import ACTION_DIM, UVAAEnv
from uavcb.runs import build_config, build_learner, evaluate_on_tasks, make_env, train
from uavcb.scenario import Scenario

DTYPE = torch.float64
NUM_UAVS = 3
TASKS = 64


def _learner(seed: int = 0, **options: object) -> tuple[UVAAEnv, MADDPG]:
    """A float64 env of ``TASKS`` tasks (N = 3) and a small MADDPG learner for it."""
    env = UVAAEnv(Scenario(num_uavs=NUM_UAVS), num_envs=TASKS, seed=seed, dtype=DTYPE)
    spec = EnvSpec(
        num_agents=env.num_agents,
        obs_dim=env.observation_dim,
        state_dim=env.state_dim,
        action_dim=ACTION_DIM,
    )
    defaults: dict[str, object] = {
        "hidden_sizes": (16, 16),
        "batch_size": 32,
        "updates_per_epoch": 3,
        "warmup_transitions": 0,
    }
    config = MADDPGConfig(**{**defaults, **options})
    return env, MADDPG(spec, config, seed=seed, dtype=DTYPE)


def _rollout(env: UVAAEnv, learner: MADDPG) -> Rollout:
    """One batch of one-slot episodes under the learner's (exploring) policy."""
    return collect_rollout(env, learner)[0]


def _without_timers(stats: dict[str, float]) -> dict[str, float]:
    return {key: value for key, value in stats.items() if not key.startswith("timers/")}


# ----------------------------------------------------------------------------- maths
def test_td_target_by_hand() -> None:
    reward = torch.tensor([[1.0, -2.0], [0.5, 3.0]], dtype=DTYPE)
    next_q = torch.tensor([[10.0, 20.0], [-4.0, 8.0]], dtype=DTYPE)
    done = torch.tensor([[False], [True]])
    expected = torch.tensor([[1.0 + 0.9 * 10.0, -2.0 + 0.9 * 20.0], [0.5, 3.0]], dtype=DTYPE)
    torch.testing.assert_close(td_target(reward, done, next_q, 0.9), expected, rtol=0, atol=0)
    # float done, per agent: the bootstrap is switched off only where done = 1
    done_per_agent = torch.tensor([[0.0, 1.0], [1.0, 0.0]], dtype=DTYPE)
    expected = torch.tensor([[1.0 + 0.9 * 10.0, -2.0], [0.5, 3.0 + 0.9 * 8.0]], dtype=DTYPE)
    torch.testing.assert_close(td_target(reward, done_per_agent, next_q, 0.9), expected)


def test_soft_update_is_polyak_average() -> None:
    _, learner = _learner()
    target = copy.deepcopy(learner.critic)
    with torch.no_grad():
        for parameter in target.parameters():
            parameter.add_(torch.randn_like(parameter))
    old = [p.detach().clone() for p in target.parameters()]
    tau = 0.3
    soft_update(target, learner.critic, tau)
    for new, before, online in zip(
        target.parameters(), old, learner.critic.parameters(), strict=True
    ):
        torch.testing.assert_close(new, tau * online + (1 - tau) * before, rtol=1e-15, atol=1e-15)
    soft_update(target, learner.critic, 1.0)  # tau = 1 copies the online network
    for new, online in zip(target.parameters(), learner.critic.parameters(), strict=True):
        assert torch.equal(new, online)


def test_critic_loss_uses_the_td_target_of_the_target_networks() -> None:
    env, learner = _learner(gamma=0.9)
    learner.buffer.add(learner._transitions(_rollout(env, learner)))
    batch = learner._sample()
    batch = {name: value[:16] for name, value in batch.items()}
    done = torch.tensor([True, False] * 8)
    batch["done"] = done[:, None].expand(16, NUM_UAVS)  # exercise the bootstrap
    with torch.no_grad():  # perturb the targets so they differ from the online networks
        for parameter in (*learner.target_actor.parameters(), *learner.target_critic.parameters()):
            parameter.add_(0.1 * torch.randn_like(parameter))
    critic = copy.deepcopy(learner.critic)
    n = NUM_UAVS
    with torch.no_grad():
        next_actions = torch.sigmoid(learner.target_actor(batch["next_obs"])).reshape(16, -1)
        next_x = torch.cat((batch["next_obs"].reshape(16, -1), next_actions), dim=-1)
        next_q = learner.target_critic(next_x[:, None].expand(16, n, -1)).squeeze(-1)
        bootstrap = (~done).to(DTYPE)[:, None]
        y = learner.config.reward_scale * batch["reward"] + 0.9 * bootstrap * next_q
        x = torch.cat((batch["obs"].reshape(16, -1), batch["actions"].reshape(16, -1)), dim=-1)
        q = critic(x[:, None].expand(16, n, -1)).squeeze(-1)
        expected_loss = (q - y).square().mean()
    loss, q_mean = learner._update_critic(batch)
    torch.testing.assert_close(loss, expected_loss[None])
    torch.testing.assert_close(q_mean, q.mean()[None])


# ----------------------------------------------------------------------------- replay buffer
def _buffer(capacity: int = 5, runs: int = 1) -> ReplayBuffer:
    return ReplayBuffer(
        capacity, {"obs": (2, 3), "done": ()}, runs=runs, dtype=DTYPE, dtypes={"done": torch.bool}
    )


def _rows(start: int, count: int) -> dict[str, torch.Tensor]:
    """Rows ``start .. start + count - 1``: row ``k`` holds obs filled with ``k``."""
    index = torch.arange(start, start + count, dtype=DTYPE)
    return {"obs": index[:, None, None].expand(count, 2, 3), "done": index % 2 == 0}


def test_replay_buffer_wraps_around_in_order() -> None:
    buffer = _buffer()
    buffer.add(_rows(0, 3))
    assert len(buffer) == 3
    buffer.add(_rows(3, 4))  # 7 rows into capacity 5: rows 2..6 remain
    assert len(buffer) == 5
    ordered = buffer.ordered()
    assert ordered["obs"].shape == (5, 2, 3)
    torch.testing.assert_close(ordered["obs"][:, 0, 0], torch.arange(2.0, 7.0, dtype=DTYPE))
    assert ordered["done"].tolist() == [True, False, True, False, True]
    buffer.add(_rows(7, 12))  # more rows than capacity: the last 5 are kept
    torch.testing.assert_close(buffer.ordered()["obs"][:, 0, 0], torch.arange(14.0, 19.0).double())


def test_replay_buffer_samples_stored_rows_reproducibly() -> None:
    buffer = _buffer()
    buffer.add(_rows(0, 3))
    buffer.add(_rows(3, 4))
    first = buffer.sample(200, [torch.Generator().manual_seed(3)])
    second = buffer.sample(200, [torch.Generator().manual_seed(3)])
    assert torch.equal(first["obs"], second["obs"]) and torch.equal(first["done"], second["done"])
    assert first["obs"].shape == (200, 1, 2, 3) and first["done"].shape == (200, 1)
    first = {name: value[:, 0] for name, value in first.items()}
    values = first["obs"][:, 0, 0]
    assert set(values.tolist()) == {2.0, 3.0, 4.0, 5.0, 6.0}  # every stored row, nothing else
    assert torch.equal(first["obs"], values[:, None, None].expand(200, 2, 3))  # rows kept whole
    assert torch.equal(first["done"], values % 2 == 0)


def test_replay_buffer_round_trip_samples_identically() -> None:
    buffer = _buffer()
    buffer.add(_rows(0, 7))
    restored = _buffer()
    restored.load_state_dict(buffer.state_dict())
    assert len(restored) == len(buffer)
    a = buffer.sample(50, [torch.Generator().manual_seed(1)])
    b = restored.sample(50, [torch.Generator().manual_seed(1)])
    assert torch.equal(a["obs"], b["obs"])
    buffer.add(_rows(7, 2))
    restored.add(_rows(7, 2))
    assert torch.equal(buffer.ordered()["obs"], restored.ordered()["obs"])


def test_replay_buffer_rejects_bad_batches() -> None:
    buffer = _buffer()
    with pytest.raises(ValueError, match="fields"):
        buffer.add({"obs": torch.zeros(2, 2, 3)})
    with pytest.raises(ValueError, match="obs"):
        buffer.add({"obs": torch.zeros(2, 3, 3), "done": torch.zeros(2, dtype=torch.bool)})
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(1, [torch.Generator()])
    with pytest.raises(ValueError, match="2 runs"):
        _buffer(runs=2).add(_rows(0, 3))


def test_replay_buffer_of_runs_keeps_each_runs_rows_and_draws() -> None:
    """R = 2 runs side by side: each run's rows, draws and saved state are those of a buffer of
    that run alone."""
    alone = [_buffer(), _buffer()]
    both = _buffer(runs=2)
    for start in (0, 3):  # 3 + 4 rows into capacity 5: both wrap around
        count = 3 + start // 3
        parts = [_rows(start, count), _rows(100 + start, count)]
        for buffer, part in zip(alone, parts, strict=True):
            buffer.add(part)
        both.add({name: torch.cat([part[name] for part in parts]) for name in parts[0]})
    generators = [torch.Generator().manual_seed(s) for s in (4, 9)]
    drawn = both.sample(30, [torch.Generator().manual_seed(s) for s in (4, 9)])
    for run, (buffer, generator) in enumerate(zip(alone, generators, strict=True)):
        own = buffer.sample(30, [generator])
        for name, value in own.items():
            assert torch.equal(drawn[name][:, run], value[:, 0]), (run, name)
        saved = both.state_dict(run)
        for name, value in buffer.state_dict()["fields"].items():
            assert torch.equal(saved["fields"][name], value), (run, name)
    restored = _buffer(runs=2)
    restored.load_run_state_dicts([both.state_dict(0), both.state_dict(1)])
    for run in range(2):
        assert all(
            torch.equal(value, both.ordered(run)[name])
            for name, value in restored.ordered(run).items()
        )


# ----------------------------------------------------------------------------- acting
def test_deterministic_actions_in_unit_box_and_zero_log_prob() -> None:
    env, learner = _learner()
    observation = env.reset()
    output = learner.act(observation.obs, observation.state, deterministic=True)
    assert output.actions.shape == (TASKS, NUM_UAVS, ACTION_DIM)
    assert bool(((output.actions >= 0) & (output.actions <= 1)).all())
    assert torch.equal(output.log_prob, torch.zeros(TASKS, NUM_UAVS, dtype=DTYPE))
    again = learner.act(observation.obs, observation.state, deterministic=True)
    assert torch.equal(output.actions, again.actions)


def test_exploration_noise_is_clipped_gaussian() -> None:
    env, learner = _learner(exploration_std=0.5)
    observation = env.reset()
    mean = learner.act(observation.obs, observation.state, deterministic=True).actions
    noisy = learner.act(observation.obs, observation.state).actions
    assert bool(((noisy >= 0) & (noisy <= 1)).all())
    assert bool((noisy == 0).any()) and bool((noisy == 1).any())  # std 0.5: clipping happens
    inside = (noisy > 0) & (noisy < 1)
    noise = (noisy - mean)[inside]
    assert abs(float(noise.mean())) < 0.1 and 0.2 < float(noise.std()) < 0.5
    _, fresh = _learner(exploration_std=0.5)  # the same seed draws the same noise
    assert torch.equal(fresh.act(observation.obs, observation.state).actions, noisy)


def test_warmup_acts_uniformly_and_does_not_update() -> None:
    env, learner = _learner(warmup_transitions=2 * TASKS)
    before = [p.detach().clone() for p in learner.actor.parameters()]
    rollout = _rollout(env, learner)
    mean = learner.act(rollout.obs, rollout.state, deterministic=True).actions
    assert float((rollout.actions - mean).abs().mean()) > 0.15  # U[0, 1], not mu(o) + noise
    stats = learner.update(rollout)
    assert math.isnan(stats["critic_loss"]) and stats["buffer_size"] == TASKS
    assert all(torch.equal(p, q) for p, q in zip(before, learner.actor.parameters(), strict=True))
    stats = learner.update(_rollout(env, learner))  # the buffer is now warm
    assert math.isfinite(stats["critic_loss"]) and stats["buffer_size"] == 2 * TASKS


# ----------------------------------------------------------------------------- networks
@pytest.mark.parametrize("runs", [1, 2])
@pytest.mark.parametrize(("critic_input", "size"), [("observations", "joint"), ("state", "own")])
def test_critic_input_is_centralised_within_its_run(
    critic_input: str, size: str, runs: int
) -> None:
    """Critic ``i`` of run ``r`` reads run ``r``'s observations (or agent ``i``'s state) and
    run ``r``'s joint action, nothing of another run's."""
    env, learner = _learner(critic_input=critic_input)
    if runs > 1:
        learner = MADDPG(learner.spec, learner.config, seed=tuple(range(runs)), dtype=DTYPE)
    n, o, s, a = NUM_UAVS, env.observation_dim, env.state_dim, ACTION_DIM
    expected = n * o + n * a if size == "joint" else s + n * a
    assert learner.critic_input_dim == expected
    assert learner.critic.in_features == expected
    observations = [env.reset() for _ in range(runs)]  # each run's own tasks
    actions = [torch.rand(TASKS, n, a, dtype=DTYPE) for _ in range(runs)]
    columns = [
        torch.cat(parts, dim=1)  # [TASKS, R N, ...]: run r's agents are columns r N .. r N + N - 1
        for parts in ([x.obs for x in observations], [x.state for x in observations], actions)
    ]
    x = learner.critic_input(columns[0], columns[1], learner._joint(columns[2]))
    assert x.shape == (TASKS, runs * n, expected)
    for run, observation in enumerate(observations):
        joint = actions[run].reshape(TASKS, -1)
        for agent in range(n):
            own = (
                observation.obs.reshape(TASKS, -1)
                if size == "joint"
                else observation.state[:, agent]
            )
            assert torch.equal(x[:, run * n + agent], torch.cat((own, joint), -1))


def test_actor_gradient_of_agent_is_dq_da_through_own_slot_only() -> None:
    """d(-Q_i)/d theta_i with the other agents' actions from the buffer (Lowe et al. Eq. 5)."""
    env, learner = _learner(max_grad_norm=1e6)
    rollout = _rollout(env, learner)
    obs, actions = rollout.obs, rollout.actions
    actor, critic = copy.deepcopy(learner.actor), copy.deepcopy(learner.critic)
    expected = []
    for agent in range(NUM_UAVS):
        actor.zero_grad()
        own = torch.sigmoid(actor(obs))[:, agent]
        joint = actions.clone()
        joint[:, agent] = own
        x = torch.cat((obs.reshape(TASKS, -1), joint.reshape(TASKS, -1)), dim=-1)
        q = critic(x[:, None].expand(TASKS, NUM_UAVS, -1))[:, agent, 0]
        (-q.mean()).backward()
        expected.append([p.grad[agent].clone() for p in actor.parameters()])
    learner._update_actor({"obs": obs, "actions": actions})
    for agent in range(NUM_UAVS):
        for grad, reference in zip(
            (p.grad[agent] for p in learner.actor.parameters()), expected[agent], strict=True
        ):
            torch.testing.assert_close(grad, reference)
    assert all(p.grad is None for p in learner.critic.parameters())  # critics not touched


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("actor_lr", 0.0),
        ("critic_lr", -1e-3),
        ("tau", 1.5),
        ("gamma", -0.1),
        ("reward_scale", 0.0),
        ("batch_size", 0),
        ("buffer_capacity", 2.5),
        ("updates_per_epoch", 0),
        ("warmup_transitions", -1),
        ("exploration_std", -0.1),
        ("critic_input", "joint"),
        ("critic_dtype", "float16"),
    ],
)
def test_config_validation_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        MADDPGConfig(**{field: value})


def test_float64_learner_keeps_float64_critics() -> None:
    env, learner = _learner(critic_dtype="bfloat16")  # the helper builds a float64 learner
    _, exact = _learner(critic_dtype="float32")
    observation = env.reset()
    joint = learner._joint(learner.act(observation.obs, observation.state, True).actions)
    q = learner.q_values(learner.critic, observation.obs, observation.state, joint)
    assert q.dtype == torch.float64
    assert torch.equal(q, exact.q_values(exact.critic, observation.obs, observation.state, joint))


def test_bfloat16_critic_values_track_float32_and_train() -> None:
    """Same weights and inputs: bf16 Q values within bf16 rounding of the fp32 ones, in fp32;
    an update runs and gives finite losses."""
    env = UVAAEnv(Scenario(num_uavs=NUM_UAVS), num_envs=TASKS, seed=0)
    spec = EnvSpec(env.num_agents, env.observation_dim, env.state_dim, ACTION_DIM)
    options = {"batch_size": 32, "updates_per_epoch": 2, "warmup_transitions": 0}
    fp32 = MADDPG(spec, MADDPGConfig(critic_dtype="float32", **options), seed=0)
    bf16 = MADDPG(spec, MADDPGConfig(critic_dtype="bfloat16", **options), seed=0)
    observation = env.reset()
    actions = fp32.act(observation.obs, observation.state, deterministic=True).actions
    joint = fp32._joint(actions)
    exact = fp32.q_values(fp32.critic, observation.obs, observation.state, joint)
    rounded = bf16.q_values(bf16.critic, observation.obs, observation.state, joint)
    assert rounded.dtype == torch.float32
    torch.testing.assert_close(rounded, exact, rtol=0.05, atol=0.02)
    stats = bf16.update(_rollout(env, bf16))
    assert math.isfinite(stats["critic_loss"]) and math.isfinite(stats["actor_loss"])


class _Interrupted(Exception):
    """Stands for a crash in the middle of training."""


def _metrics(run_dir: Path) -> list[dict[str, str]]:
    """metrics.csv rows without the wall-time columns."""
    with (run_dir / "metrics.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return [
        {k: v for k, v in row.items() if not k.startswith("timers/") and "per_s" not in k}
        for row in rows
    ]


def test_training_loop_resume_reproduces_an_uninterrupted_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Checkpoints hold buffer, targets, optimisers and RNG: a resumed run logs the same CSV."""
    overrides = [
        f"runs_dir={tmp_path}",
        "epochs=6",
        "eval_every=2",
        "checkpoint_every=3",
        "scenario.num_uavs=3",
        "tasks_per_epoch=32",
        "eval_tasks=32",
        "learner.hidden_sizes=[8,8]",
        "learner.batch_size=16",
        "learner.updates_per_epoch=2",
        "learner.warmup_transitions=64",  # epoch 0 only fills the buffer (NaN losses)
    ]
    straight = train(build_config("maddpg", None, [*overrides, "name=straight"]), progress=False)
    config = build_config("maddpg", None, [*overrides, "name=resumed"])
    original_update = MADDPG.update_runs

    def failing_update(self: MADDPG, rollout: Rollout) -> list[dict[str, float]]:
        if len(self.buffer) == 4 * 32:
            raise _Interrupted  # the update of epoch 4 never finishes
        return original_update(self, rollout)

    monkeypatch.setattr(MADDPG, "update_runs", failing_update)
    with pytest.raises(_Interrupted):
        train(config, progress=False)
    monkeypatch.setattr(MADDPG, "update_runs", original_update)
    train(config, resume=True, progress=False)
    rows = _metrics(config.run_dir)
    assert rows == _metrics(straight)
    assert rows[0]["losses/critic_loss"] == "nan" and rows[1]["losses/critic_loss"] != "nan"


# ----------------------------------------------------------------------------- learning
def _learning_curve(overrides: list[str], epochs: int) -> tuple[dict[str, float], dict[str, float]]:
    """Deterministic eval metrics of the initial and the trained policy on fixed tasks."""
    config = build_config("maddpg", None, overrides)
    env = make_env(config, config.tasks_per_epoch, seed=config.seed)
    eval_env = make_env(config, config.eval_tasks, seed=config.eval_seed)
    tasks = eval_env.sample_tasks()
    learner = build_learner(config, env)
    initial = evaluate_on_tasks(learner, eval_env, tasks)
    for _ in range(epochs):
        rollout, _ = collect_rollout(env, learner)
        learner.update(rollout)
    return initial, evaluate_on_tasks(learner, eval_env, tasks)


def test_maddpg_learns_small_scenario() -> None:
    # Measured (seeds 0-2, ~0.1 s an epoch): initial eval reward 53-56 (every UAV near the box
    # centre: d_min penalties, 6 violated pairs), 89.1-89.7 after 40 epochs (4 random-action
    # warm-up epochs), +34 to +36; violated pairs 6 -> 0.
    initial, final = _learning_curve(
        [
            "scenario.num_uavs=4",
            "tasks_per_epoch=128",
            "eval_tasks=256",
            "learner.hidden_sizes=[32,32]",
            "learner.warmup_transitions=512",
            "seed=0",
        ],
        epochs=40,
    )
    assert final["eval/reward"] - initial["eval/reward"] > 20.0, (initial, final)
    assert final["eval/violations"] < 0.2 * initial["eval/violations"], (initial, final)


@pytest.mark.slow
def test_maddpg_learns_paper_scenario() -> None:
    # Measured (seed 0, N = 16, 300 epochs of 200 tasks, ~1.2 s an epoch, ~6.5 min): eval reward
    # -85.7 -> 85.2 (80.5, 83.6, 74.1, 80.4, 82.8 at epochs 50-250), violated pairs 119 -> 0.04.
    initial, final = _learning_curve(
        ["tasks_per_epoch=200", "eval_tasks=256", "seed=0"], epochs=300
    )
    assert final["eval/reward"] - initial["eval/reward"] > 120.0, (initial, final)
    assert final["eval/violations"] < 0.1 * initial["eval/violations"], (initial, final)
