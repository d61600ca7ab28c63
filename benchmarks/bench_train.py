"""Training throughput: wall time per epoch split into rollout / actor update / critic update,
and the projected time of the paper-scale run (2000 epochs x 200 episodes, N = 16).

    python benchmarks/bench_train.py [--algo hatrpo-ucb] [--epochs 20] [--threads 1] [key=value ...]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from uavcb.algos.base import Rollout
from uavcb.runs import build_config, build_learner, make_env

PAPER_EPOCHS = 2000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="hatrpo-ucb")
    parser.add_argument("--epochs", type=int, default=20, help="timed epochs (after 3 warm-up)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    config = build_config(args.algo, "paper", args.overrides)
    env = make_env(config, config.tasks_per_epoch, seed=config.seed)
    learner = build_learner(config, env)
    rows: list[dict[str, float]] = []
    for epoch in range(args.epochs + 3):
        tick = time.perf_counter()
        with torch.no_grad():
            observation = env.reset()
            policy = learner.act(observation.obs, observation.state)
            result = env.step(policy.actions)
        rollout_s = time.perf_counter() - tick
        stats = learner.update(
            Rollout(
                observation.obs,
                observation.state,
                policy.actions,
                policy.log_prob,
                result.reward,
                result.obs,
                result.state,
            )
        )
        total_s = time.perf_counter() - tick
        if epoch >= 3:
            rows.append(
                {
                    "rollout": rollout_s,
                    "actor": stats.get("timers/actor_update_s", 0.0),
                    "critic": stats.get("timers/critic_update_s", 0.0),
                    "total": total_s,
                }
            )
    median = {key: statistics.median(row[key] for row in rows) for key in rows[0]}
    print(
        f"{args.algo}: N={config.scenario.num_uavs}, {config.tasks_per_epoch} tasks/epoch, "
        f"device={config.device}, threads={args.threads}, {args.epochs} timed epochs (median)"
    )
    for key in ("rollout", "actor", "critic", "total"):
        share = median[key] / median["total"]
        print(f"  {key:8s} {median[key] * 1e3:8.1f} ms/epoch  ({share:5.1%})")
    projected = median["total"] * PAPER_EPOCHS
    print(f"  episodes/s {config.tasks_per_epoch / median['total']:,.0f}")
    print(
        f"projected paper-scale run ({PAPER_EPOCHS} x {config.tasks_per_epoch} episodes, "
        f"without evaluation/logging): {projected / 60:.1f} min (target <= 5 min)"
    )


if __name__ == "__main__":
    main()
