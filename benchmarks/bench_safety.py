"""The C5 safety layer (``uavcb.env.safety.separate``): time per call against the share of tasks
with a violating pair, beside one pairwise-distance pass over every task (what a call must do
at least: the check of its first round). Each round works on the tasks that still violate, so
a call where few tasks violate costs little more than its first round; rounds over every task
would cost what the 100 % row costs as soon as one task needs as many rounds.

Decisions are sampled starts (every pair >= d_min apart) with, in the given share of tasks,
the whole swarm gathered within 1 m of its first UAV (a cluster that takes many rounds).
Thread CPU time on one thread, median of ``--repeats`` calls.

    python benchmarks/bench_safety.py [--tasks 2800] [--uavs 16] [--repeats 20]
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Callable

import torch
from roofline import clock

from uavcb.env import UVAAEnv
from uavcb.env.safety import separate, violated_pairs
from uavcb.physics.array import pairwise_distances
from uavcb.scenario import Scenario

SHARES = (0.0, 0.001, 0.01, 0.1, 1.0)
"""Shares of the tasks given a violating pair."""


def _median_s(call: Callable[[], object], repeats: int) -> float:
    timer = clock()
    call()
    times = []
    for _ in range(repeats):
        start = timer()
        call()
        times.append(timer() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", type=int, default=2800, help="B (14 runs x 200 tasks)")
    parser.add_argument("--uavs", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    scenario = Scenario(num_uavs=args.uavs)
    starts = UVAAEnv(scenario, num_envs=args.tasks, seed=0).sample_positions(args.tasks)
    low, high = torch.tensor(scenario.box_low), torch.tensor(scenario.box_high)
    one_pass = _median_s(lambda: pairwise_distances(starts) < scenario.d_min_m, args.repeats)
    print(f"B = {args.tasks}, N = {args.uavs}, float32, one thread")
    print(f"one pairwise pass over every task: {one_pass * 1e3:.2f} ms")
    print(f"{'violating tasks':>16} {'ms per call':>12} {'x one pass':>11} {'pairs left':>11}")
    for share in SHARES:
        decided = starts.clone()
        moved = torch.arange(round(share * args.tasks))
        spread = torch.rand(len(moved), args.uavs, 3, generator=torch.Generator().manual_seed(1))
        decided[moved] = decided[moved, :1] + spread / 3**0.5
        decided = torch.maximum(torch.minimum(decided, high), low)  # decisions lie in the box
        seconds = _median_s(lambda d=decided: separate(d, scenario), args.repeats)
        left = int(violated_pairs(separate(decided, scenario), scenario.d_min_m).sum())
        print(
            f"{len(moved):>7} ({share:6.1%}) {seconds * 1e3:>12.2f} "
            f"{seconds / one_pass:>11.1f} {left:>11}"
        )


if __name__ == "__main__":
    main()
