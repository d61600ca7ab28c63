"""One Fisher-vector product of HATRPO's trust-region step (the Gauss-Newton form,
:func:`uavcb.algos.trust_region.gauss_newton_fvp` on
:class:`uavcb.policies.actor.AgentLinearisation`) for one agent of each of R runs: time per run,
its matmul FLOP rate, and the same-run ``bmm`` roofline of one ``[200 x 64] x [64 x 64]``
product per run.

HATRPO's update is N x ``cg_iterations`` of these products in sequence (160 at N = 16), so their
rate bounds the solo update; a batch of R runs multiplies R agents' matrices in one ``bmm``.

    python benchmarks/bench_fvp.py [--runs 1 2 4 8 16] [--samples 200] [--repeats 50] [k=v ...]
"""

from __future__ import annotations

import argparse

import torch
from roofline import count_flops, matmul_flops_per_s, median_seconds

from uavcb.algos.trust_region import gauss_newton_fvp
from uavcb.policies.actor import AgentLinearisation, StackedActor
from uavcb.runs import build_config, make_env

CPU = torch.device("cpu")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="hatrpo-ucb")
    parser.add_argument("--runs", nargs="+", type=int, default=[1, 2, 4, 8, 16])
    parser.add_argument("--samples", type=int, default=200, help="tasks per epoch (batch)")
    parser.add_argument("--repeats", type=int, default=50, help="timed products (median)")
    parser.add_argument("overrides", nargs="*", metavar="key=value")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = build_config(args.algo, "paper", args.overrides)
    env = make_env(config, 1, seed=0)
    learner = config.learner
    width = learner.hidden_sizes[-1]
    print(
        f"{args.algo}: obs {env.observation_dim}, hidden {list(learner.hidden_sizes)}, "
        f"{args.samples} samples per agent, one thread"
    )
    header = ("R", "ms per product", "ms per run", "GFLOP/s", "bmm roofline")
    print("{:>3s} {:>15s} {:>11s} {:>8s} {:>13s}".format(*header))
    generator = torch.Generator().manual_seed(0)
    for runs in args.runs:
        actor = StackedActor(
            runs, env.observation_dim, 4, learner.policy, learner.hidden_sizes, generator=generator
        )
        obs = torch.rand(runs, args.samples, env.observation_dim, generator=generator)
        theta = actor.flat_agent_params(list(range(runs)))
        policy = AgentLinearisation(actor, obs, theta)
        fvp = gauss_newton_fvp(
            policy.jvp, policy.vjp, actor.head.fisher(policy.params), learner.fvp_damping
        )
        vector = torch.randn(theta.shape, generator=generator)
        seconds = median_seconds(lambda fvp=fvp, vector=vector: fvp(vector), CPU, args.repeats)
        flops = count_flops(lambda fvp=fvp, vector=vector: fvp(vector))
        rate = matmul_flops_per_s((runs, args.samples, width, width))
        print(
            f"{runs:3d} {seconds * 1e3:15.3f} {seconds * 1e3 / runs:11.3f} "
            f"{flops / seconds / 1e9:8.1f} {rate / 1e9:10.1f} GFLOP/s"
        )


if __name__ == "__main__":
    main()
