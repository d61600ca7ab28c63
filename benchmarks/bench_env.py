"""Environment throughput: task-steps per second of reset + step, one CPU thread by default.

Prints the headline (B = 4096, N = 16, float32), B and N scaling rows, and the PettingZoo adapter
stepping one task at a time, with the ratio of the two.

    python benchmarks/bench_env.py [--device cpu] [--threads 1] [--repeats 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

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
    print(f"{'B':>6} {'N':>4} {'task-steps/s':>14}")
    print(f"{4096:>6} {16:>4} {headline:>14,.0f}   <- headline (target >= 1e5)")
    for num_envs, num_uavs in (
        (256, 16),
        (1024, 16),
        (16384, 16),
        (4096, 4),
        (4096, 8),
        (1024, 32),
        (256, 64),
    ):
        rate = batched_throughput(num_envs, num_uavs, args.device, args.repeats)
        print(f"{num_envs:>6} {num_uavs:>4} {rate:>14,.0f}")
    adapter = adapter_throughput(16, 300)
    print(f"PettingZoo adapter, one task at a time (N=16): {adapter:,.0f} task-steps/s")
    print(f"batched / adapter ratio: {headline / adapter:,.0f}x")


if __name__ == "__main__":
    main()
