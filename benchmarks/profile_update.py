"""Operations per update: aten calls per epoch of a learner's update and their split into the
matmul family, transcendentals and the rest (element-wise and bookkeeping), by torch.profiler on
one thread, after warm-up epochs (``bench_train.Timed``'s learner on its own env).

    python benchmarks/profile_update.py [--algo hatrpo-ucb] [--warmup 3] [--epochs 3] [k=v ...]

Prints the calls per epoch and the self-CPU-time share of each category, then the most frequent
operators. Only the update is profiled (the rollout is collected outside the profiler).
"""

from __future__ import annotations

import argparse
from collections import Counter

import torch
from bench_train import Timed
from torch.profiler import ProfilerActivity, profile

MATMUL = {"aten::mm", "aten::bmm", "aten::addmm", "aten::addmm_", "aten::baddbmm", "aten::dot"}
"""Operators of the matmul family, the kernels themselves (``matmul`` and ``linear`` are wrappers
that dispatch to them and count as bookkeeping; the conjugate gradient's ``dot`` counts here)."""
TRANSCENDENTAL = {
    "aten::digamma",
    "aten::lgamma",
    "aten::polygamma",
    "aten::sqrt",
    "aten::exp",
    "aten::log",
    "aten::log1p",
    "aten::sigmoid",
    "aten::softplus",
    "aten::softplus_backward",
}
"""Operators that evaluate special or transcendental functions."""


def category(name: str) -> str:
    """``matmul``, ``transcendental`` or ``rest`` for an aten operator name."""
    if name in MATMUL:
        return "matmul"
    if name in TRANSCENDENTAL:
        return "transcendental"
    return "rest"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="hatrpo-ucb")
    parser.add_argument("--warmup", type=int, default=3, help="unprofiled epochs first")
    parser.add_argument("--epochs", type=int, default=3, help="profiled epochs")
    parser.add_argument("--top", type=int, default=25, help="operators listed")
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args()
    torch.set_num_threads(1)
    run = Timed(args.algo, args.overrides)
    for _ in range(args.warmup):
        run.learner.update(run.collect())
    rollouts = [run.collect() for _ in range(args.epochs)]
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for rollout in rollouts:
            run.learner.update(rollout)
    calls: Counter[str] = Counter()
    self_us: Counter[str] = Counter()
    for event in prof.key_averages():
        if event.key.startswith("aten::"):
            calls[event.key] += event.count
            self_us[event.key] += event.self_cpu_time_total
    total_calls = sum(calls.values())
    total_us = sum(self_us.values())
    print(
        f"{args.algo}: {total_calls / args.epochs:,.0f} aten calls per epoch, "
        f"{total_us / args.epochs / 1e3:.1f} ms aten self CPU per epoch "
        f"({args.epochs} profiled epochs after {args.warmup})"
    )
    for name in ("matmul", "transcendental", "rest"):
        n = sum(c for op, c in calls.items() if category(op) == name)
        t = sum(s for op, s in self_us.items() if category(op) == name)
        print(
            f"  {name:15s} {n / args.epochs:8,.0f} calls/epoch  {t / max(total_us, 1):6.1%} "
            "of self time"
        )
    print(f"  {'operator':28s} {'calls/epoch':>11s} {'self ms/epoch':>13s}")
    for op, n in calls.most_common(args.top):
        print(f"  {op:28s} {n / args.epochs:11,.0f} {self_us[op] / args.epochs / 1e3:13.2f}")


if __name__ == "__main__":
    main()
