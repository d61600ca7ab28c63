"""Training throughput: time per epoch split into rollout / actor update / critic update (CPU
time of the thread on CPU with one thread, :func:`roofline.clock`; wall time otherwise),
the projected time of the paper-scale run (2000 epochs x 200 episodes, N = 16), and the update's
matmul FLOPs against a batched matmul's FLOP rate measured in the same run (the roofline ratio:
measured time / time at that rate; 1 = arithmetic-bound).

    python benchmarks/bench_train.py [--algo hatrpo-ucb] [--epochs 20] [--threads 1] [key=value ...]
    python benchmarks/bench_train.py --algo maddpg --vs learner.critic_dtype=bfloat16
"""

from __future__ import annotations

import argparse
import statistics

import torch
from roofline import clock, count_flops, matmul_flops_per_s

from uavcb.algos.base import Rollout, collect_rollout
from uavcb.runs import build_config, build_learner, make_env

PAPER_EPOCHS = 2000


class Timed:
    """One learner on its own env, timed epoch by epoch (rollout / actor / critic / total)."""

    def __init__(self, algo: str, overrides: list[str]) -> None:
        self.config = build_config(algo, "paper", overrides)
        self.env = make_env(self.config, self.config.tasks_per_epoch, seed=self.config.seed)
        self.learner = build_learner(self.config, self.env)
        self.rows: list[dict[str, float]] = []

    def collect(self) -> Rollout:
        return collect_rollout(self.env, self.learner)[0]

    def epoch(self, record: bool) -> None:
        now = clock(self.config.device)
        tick = now()
        rollout = self.collect()
        rollout_s = now() - tick
        stats = self.learner.update(rollout)
        if self.config.device.startswith("cuda"):
            torch.cuda.synchronize()
        total = now() - tick
        if record:
            # the learner times its actor and critic parts by the wall clock: their shares of
            # the update apportion the update's time of this benchmark's clock
            actor = stats.get("timers/actor_update_s", 0.0)
            critic = stats.get("timers/critic_update_s", 0.0)
            update = total - rollout_s
            share = actor / (actor + critic) if actor + critic > 0 else 0.0
            self.rows.append(
                {
                    "rollout": rollout_s,
                    "actor": share * update,
                    "critic": (1.0 - share) * update,
                    "total": total,
                }
            )

    def report(self, label: str, threads: int) -> dict[str, float]:
        """Print the median breakdown and the roofline ratio; return the medians."""
        config, rows = self.config, self.rows
        rollout = self.collect()
        flops = count_flops(lambda: self.learner.update(rollout))  # one more update's arithmetic
        median = {key: statistics.median(row[key] for row in rows) for key in rows[0]}
        print(
            f"{label}: N={config.scenario.num_uavs}, {config.tasks_per_epoch} tasks/epoch, "
            f"device={config.device}, threads={threads}, {len(rows)} timed epochs (median)"
        )
        for key in ("rollout", "actor", "critic", "total"):
            share = median[key] / median["total"]
            print(f"  {key:8s} {median[key] * 1e3:8.1f} ms/epoch  ({share:5.1%})")
        n = config.scenario.num_uavs
        rate = matmul_flops_per_s((n, config.tasks_per_epoch, 64, 64), config.device)
        update_s = median["actor"] + median["critic"]
        print(
            f"  update: {flops / 1e9:.3f} GFLOP of matmuls; roofline {rate / 1e9:.0f} GFLOP/s "
            f"({n} x {config.tasks_per_epoch}x64 @ 64x64 bmm) -> {flops / rate * 1e3:.1f} ms; "
            f"measured {update_s * 1e3:.1f} ms = {update_s * rate / max(flops, 1):.1f}x the "
            "roofline"
        )
        projected = median["total"] * PAPER_EPOCHS
        print(f"  episodes/s {config.tasks_per_epoch / median['total']:,.0f}")
        print(
            f"projected paper-scale run ({PAPER_EPOCHS} x {config.tasks_per_epoch} episodes, "
            f"without evaluation/logging): {projected:.0f} s"
        )
        return median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="hatrpo-ucb")
    parser.add_argument("--epochs", type=int, default=20, help="timed epochs (after the warm-up)")
    parser.add_argument(
        "--warmup", type=int, default=6, help="untimed epochs first (MADDPG: 5 fill its buffer)"
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--vs",
        action="append",
        default=[],
        metavar="key=value",
        help="also time a second learner with these overrides on top, epochs interleaved with "
        "the first, and print the paired per-epoch time ratio (e.g. learner.critic_dtype=bfloat16)",
    )
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    runs = [Timed(args.algo, args.overrides)]
    if args.vs:
        runs.append(Timed(args.algo, [*args.overrides, *args.vs]))
    for epoch in range(args.epochs + args.warmup):
        for run in runs:
            run.epoch(record=epoch >= args.warmup)
    runs[0].report(args.algo, args.threads)
    if args.vs:
        runs[1].report(f"{args.algo} {' '.join(args.vs)}", args.threads)
        ratios = [b["total"] / a["total"] for a, b in zip(runs[0].rows, runs[1].rows, strict=True)]
        updates = [
            (b["actor"] + b["critic"]) / (a["actor"] + a["critic"])
            for a, b in zip(runs[0].rows, runs[1].rows, strict=True)
        ]
        print(
            f"paired per-epoch ratio ({' '.join(args.vs)} / baseline), median of "
            f"{len(ratios)} epochs: total {statistics.median(ratios):.2f}, "
            f"update {statistics.median(updates):.2f}"
        )


if __name__ == "__main__":
    main()
