"""Environment throughput: task-steps per second of reset + step, one CPU thread by default
(per CPU-second of the thread on CPU with one thread, so a busy machine does not lower it).

Prints the headline (B = 4096, N = 16, float32), B and N scaling rows, then, in the same run,
the ways in from other libraries beside the core env: the native TorchRL env (B = 4096; the
best of three rounds alternating with the core, as other processes share the CPU), the
PettingZoo adapter stepping one task at a time, and TorchRL's ``PettingZooWrapper`` over it.
The TorchRL rows need ``pip install -e '.[torchrl]'``. Each batched row also prints its
memory-bandwidth roofline measured in the same run: the bytes of a task's outputs
(observations, states, rewards) times task-steps/s, over a large copy's bytes/s.

    python benchmarks/bench_env.py [--device cpu] [--threads 1] [--repeats 10]
"""

from __future__ import annotations

import argparse
import importlib.util
import time
import warnings
from collections.abc import Callable

import numpy as np
import torch
from roofline import copy_bytes_per_s

from uavcb.env import UVAAEnv
from uavcb.env.pettingzoo import parallel_env
from uavcb.scenario import Scenario


def _actions(num_envs: int, num_uavs: int, device: str, dtype: torch.dtype) -> torch.Tensor:
    generator = torch.Generator(device=device).manual_seed(1)
    return torch.rand(num_envs, num_uavs, 4, generator=generator, device=device, dtype=dtype)


def _timed(play: Callable[[], object], device: str, repeats: int) -> float:
    """Seconds of ``repeats`` calls of ``play`` after two warm-up calls: wall time on CUDA,
    this thread's CPU time on CPU (one torch thread: CPU-seconds, which other processes on
    the machine do not inflate)."""
    for _ in range(2):
        play()
    cuda = device.startswith("cuda")
    clock = time.perf_counter if cuda or torch.get_num_threads() > 1 else time.thread_time
    if cuda:
        torch.cuda.synchronize()
    start = clock()
    for _ in range(repeats):
        play()
    if cuda:
        torch.cuda.synchronize()
    return clock() - start


def batched_throughput(
    num_envs: int,
    num_uavs: int,
    device: str,
    repeats: int,
    dtype: torch.dtype = torch.float32,
    terminal_observation: bool = False,
) -> float:
    """Task-steps per second of ``reset(); step(actions)`` on B tasks of N UAVs (and reading the
    observations after the step if ``terminal_observation``)."""
    env = UVAAEnv(
        Scenario(num_uavs=num_uavs), num_envs=num_envs, device=device, seed=0, dtype=dtype
    )
    actions = _actions(num_envs, num_uavs, device, dtype)

    def play() -> None:
        env.reset()
        result = env.step(actions)
        if terminal_observation:
            result.observation  # noqa: B018 (computed on first access)

    return num_envs * repeats / _timed(play, device, repeats)


def torchrl_throughput(
    num_envs: int, num_uavs: int, device: str, repeats: int, terminal_observation: bool = False
) -> float:
    """Task-steps per second of the native TorchRL env: ``step_and_maybe_reset`` (a step of
    every task, then the reset of every task), as a TorchRL collector drives it."""
    from uavcb.env.torchrl import make_torchrl_env

    env = make_torchrl_env(
        num_envs,
        seed=0,
        device=device,
        scenario=Scenario(num_uavs=num_uavs),
        terminal_observation=terminal_observation,
    )
    actions = _actions(num_envs, num_uavs, device, torch.float32)
    tensordict = env.reset()

    def play() -> None:
        nonlocal tensordict
        tensordict.set(env.action_key, actions)
        _, tensordict = env.step_and_maybe_reset(tensordict)

    return num_envs * repeats / _timed(play, device, repeats)


def wrapper_throughput(num_uavs: int, episodes: int) -> float:
    """Task-steps per second of TorchRL's ``PettingZooWrapper`` over the adapter (random
    actions from its spec, one task per step)."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TorchRL names the PettingZoo version it tests with
        env = PettingZooWrapper(env=parallel_env(scenario=Scenario(num_uavs=num_uavs), seed=0))
    env.rollout(2, break_when_any_done=False)
    start = time.perf_counter()
    env.rollout(episodes, break_when_any_done=False)
    return episodes / (time.perf_counter() - start)


def output_bytes_per_task(num_uavs: int) -> int:
    """Bytes of one task's reset and step outputs: observations, global states, rewards."""
    env = UVAAEnv(Scenario(num_uavs=num_uavs), num_envs=1, seed=0)
    observation = env.reset()
    result = env.step(torch.rand(1, num_uavs, 4))
    tensors = (*observation, result.reward, result.obs, result.state)
    return sum(t.numel() * t.element_size() for t in tensors)


def adapter_throughput(num_uavs: int, episodes: int) -> float:
    """Task-steps per second of the PettingZoo adapter, one task per reset/step."""
    env = parallel_env(scenario=Scenario(num_uavs=num_uavs), seed=0)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(episodes):
        env.reset()
        env.step({agent: rng.random(4, dtype=np.float32) for agent in env.agents})
    return episodes / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    headline = batched_throughput(4096, 16, args.device, args.repeats)
    print(f"device={args.device} threads={args.threads} float32")
    bandwidth = copy_bytes_per_s(64 * 2**20, args.device)
    print(f"copy bandwidth (64 MiB, same run): {bandwidth / 1e9:.1f} GB/s")
    print(f"{'B':>6} {'N':>4} {'task-steps/s':>14} {'bytes/task':>11} {'x roofline':>11}")

    def row(num_envs: int, num_uavs: int, rate: float, note: str = "") -> None:
        size = output_bytes_per_task(num_uavs)
        ratio = bandwidth / (rate * size)
        print(f"{num_envs:>6} {num_uavs:>4} {rate:>14,.0f} {size:>11,} {ratio:>10.1f}x{note}")

    row(4096, 16, headline, "   <- headline (target >= 5e5)")
    for num_envs, num_uavs in (
        (256, 16),
        (1024, 16),
        (16384, 16),
        (4096, 4),
        (4096, 8),
        (4096, 32),
        (4096, 64),
    ):
        row(num_envs, num_uavs, batched_throughput(num_envs, num_uavs, args.device, args.repeats))

    print("\nthe ways in from other libraries, same run (N=16, task-steps/s):")
    b, n, device, repeats = 4096, 16, args.device, args.repeats
    batched: dict[str, Callable[[], float]] = {
        f"core UVAAEnv, B={b}": lambda: batched_throughput(b, n, device, repeats),
        f"core UVAAEnv + terminal observation, B={b}": lambda: batched_throughput(
            b, n, device, repeats, terminal_observation=True
        ),
    }
    has_torchrl = importlib.util.find_spec("torchrl") is not None
    if has_torchrl:
        batched[f"TorchRL env (make_torchrl_env), B={b}"] = lambda: torchrl_throughput(
            b, n, device, repeats
        )
        batched[f"TorchRL env, terminal_observation=True, B={b}"] = lambda: torchrl_throughput(
            b, n, device, repeats, terminal_observation=True
        )
    rows = dict.fromkeys(batched, 0.0)
    for _ in range(3):  # alternate and keep the best: other processes share the CPU
        for name, measure in batched.items():
            rows[name] = max(rows[name], measure())
    rows["PettingZoo adapter, one task at a time"] = adapter_throughput(n, 300)
    if has_torchrl:
        rows["TorchRL PettingZooWrapper over the adapter"] = wrapper_throughput(n, 50)
    core = rows[f"core UVAAEnv, B={b}"]
    for name, rate in rows.items():
        print(f"{name:<48} {rate:>12,.0f}   {rate / core:>7.3f}x core")
    if not has_torchrl:
        print("(TorchRL rows skipped: pip install -e '.[torchrl]')")


if __name__ == "__main__":
    main()
