"""Many runs in one process: per-run cost of R seeds trained at once (``uavcb train --seeds``)
against one run alone, and the peak memory of the process.

Each (learner, R) is measured in a fresh process (so its peak RSS is its own): R task envs draw
their tasks, one env steps the R T tasks, the batched learner updates (the epoch of
:func:`uavcb.runs.loop.train_runs`, evaluation and checkpoints aside). The per-run cost is the
median epoch time (CPU time of the thread with one thread, :func:`roofline.clock`) over R,
relative to R = 1; the RSS ratio is the process's peak RSS over that of R = 1. The first epoch
is not timed, nor are those that fill an off-policy learner's buffer before its first update
(MADDPG: ``warmup_transitions`` / ``tasks_per_epoch``, 5 at the paper's budget); MADDPG's peak
RSS holds its R runs' replay buffers, allocated in full at the start (518 MB a run at N = 16,
:mod:`uavcb.algos.replay`).

    python benchmarks/bench_batched.py [--algos hatrpo-ucb mappo] [--runs 1 2 4 8 16]
        [--epochs 3] [key=value ...]
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys

import torch
from roofline import clock

from uavcb.algos.base import collect_rollout, update_runs
from uavcb.env.core import Task
from uavcb.runs import build_config, build_learner, make_env

LEARNERS = ("hatrpo-ucb", "hatrpo", "hatrpo-ucb-d", "mappo", "ippo", "maddpg")
"""The batched learners."""


def measure(algo: str, runs: int, epochs: int, overrides: list[str]) -> dict[str, float]:
    """Median epoch time [s] of ``runs`` seeds trained at once, and the process's peak RSS."""
    torch.set_num_threads(1)
    configs = [build_config(algo, "paper", [*overrides, f"seed={seed}"]) for seed in range(runs)]
    first = configs[0]
    task_envs = [make_env(c, c.tasks_per_epoch, seed=c.seed) for c in configs]
    env = make_env(first, runs * first.tasks_per_epoch, seed=first.seed)
    learner = build_learner(first, env, seeds=tuple(range(runs)) if runs > 1 else None)
    now = clock(first.device)
    filling = math.ceil(getattr(first.learner, "warmup_transitions", 0) / first.tasks_per_epoch)
    untimed = 1 + filling  # the first epoch warms up; a replay buffer fills before updates
    times = []
    for epoch in range(untimed + epochs):
        tick = now()
        drawn = [task_env.sample_tasks() for task_env in task_envs]
        tasks = Task.concatenate(drawn)
        rollout, _ = collect_rollout(env, learner, tasks)
        update_runs(learner, rollout)
        if epoch >= untimed:
            times.append(now() - tick)
    peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"epoch_s": statistics.median(times), "peak_rss_mib": peak_kib / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=list(LEARNERS))
    parser.add_argument("--runs", nargs="+", type=int, default=[1, 2, 4, 8, 16])
    parser.add_argument("--epochs", type=int, default=3, help="timed epochs per measurement")
    parser.add_argument("--child", nargs=2, metavar=("ALGO", "R"), help=argparse.SUPPRESS)
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args()
    if args.child:
        algo, runs = args.child[0], int(args.child[1])
        print(json.dumps(measure(algo, runs, args.epochs, args.overrides)))
        return
    print(
        f"per-run cost of R runs in one process vs one run alone; {args.epochs} timed epochs "
        f"(median), one thread; overrides: {' '.join(args.overrides) or 'none (paper: N=16, '}"
        f"{'' if args.overrides else '200 tasks/epoch)'}"
    )
    print(
        f"{'learner':14s} {'R':>3s} {'epoch [s]':>10s} {'per run [s]':>12s} {'vs R=1':>7s} "
        f"{'peak RSS [MiB]':>15s} {'RSS vs R=1':>10s}"
    )
    for algo in args.algos:
        solo: dict[str, float] = {}
        for runs in args.runs:
            out = subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--child",
                    algo,
                    str(runs),
                    "--epochs",
                    str(args.epochs),
                    *args.overrides,
                ],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            result = json.loads(out.strip().splitlines()[-1])
            per_run = result["epoch_s"] / runs
            solo = solo or {"per_run": per_run, "rss": result["peak_rss_mib"]}
            print(
                f"{algo:14s} {runs:3d} {result['epoch_s']:10.3f} {per_run:12.4f} "
                f"{per_run / solo['per_run']:7.2f} {result['peak_rss_mib']:15.0f} "
                f"{result['peak_rss_mib'] / solo['rss']:10.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
