"""Environment throughput: task-steps per second of reset + step, one CPU thread by default.

Prints the headline (B = 4096, N = 16, float32), B and N scaling rows (N = 4..64), the PettingZoo
adapter stepping one task at a time, with the ratio of the two, and the memory-bandwidth roofline
measured in the same run: the bytes of a task's outputs (observations, states, rewards) times
task-steps/s, over a large copy's bytes/s.

    python benchmarks/bench_env.py [--device cpu] [--threads 1] [--repeats 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from roofline import copy_bytes_per_s

from uavcb.env import UVAAEnv
from uavcb.env.pettingzoo import parallel_env
from uavcb.scenario import Scenario


def batched_throughput(
    num_envs: int, num_uavs: int, device: str, repeats: int, dtype: torch.dtype = torch.float32
) -> float:
    """Task-steps per second of ``reset(); step(actions)`` on B tasks of N UAVs."""
    env = UVAAEnv(
        Scenario(num_uavs=num_uavs), num_envs=num_envs, device=device, seed=0, dtype=dtype
    )
    generator = torch.Generator(device=device).manual_seed(1)
    actions = torch.rand(num_envs, num_uavs, 4, generator=generator, device=device, dtype=dtype)
    for _ in range(2):
        env.reset()
        env.step(actions)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    start = time.perf_counter()
    for _ in range(repeats):
        env.reset()
        env.step(actions)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return num_envs * repeats / (time.perf_counter() - start)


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
    adapter = adapter_throughput(16, 300)
    print(f"PettingZoo adapter, one task at a time (N=16): {adapter:,.0f} task-steps/s")
    print(f"batched / adapter ratio: {headline / adapter:,.0f}x")


if __name__ == "__main__":
    main()
