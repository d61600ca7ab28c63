"""Array-gain throughput: the exact closed form against the sphere quadrature it replaces.

The closed form ``G = (sum I)^2 / (I^T S I)`` costs O(N^2) per task. The quadrature reference
(:func:`uavcb.physics.directivity_quadrature`) needs a grid fine enough for a 100 m array
(k L ~ 50 rad/m x 141 m ~ 7000 rad, so thousands of nodes per axis). This script

1. times the closed form on B random tasks (positions uniform in the paper's
   100 m x 100 m x [100, 120] m box, weights uniform in [0, 1], directions uniform on the lower
   hemisphere), after a warm-up;
2. refines (n_theta, n_phi = 2 n_theta) by a factor sqrt(2) per axis on a few tasks at once
   until two successive grids are within ``--tol`` of the float64 closed form on all of them,
   and reports the coarser grid with its time per gain (time of the few tasks / their number).

Below the grid that resolves the array the quadrature error is pseudo-random (aliasing), of
order 1e-3 already on coarse grids: one task can meet 1e-3 by luck on a grid that fails the
next task, so the error is the maximum over several tasks. ``--converged`` also refines until
two grids agree to ``tol / 100``, where the quadrature has converged (slow).

    python benchmarks/bench_gain.py [--batch 4096] [--agents 16] [--repeats 20] [--threads 1]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from uavcb.physics import array_gain, directivity_quadrature, wavelength

LAMBDA = wavelength(2.4e9)
BOX_LOW = (-50.0, -50.0, 100.0)
BOX_HIGH = (50.0, 50.0, 120.0)


@dataclass(frozen=True)
class Tasks:
    """``B`` random beamforming tasks: positions ``[B, N, 3]`` [m], weights ``[B, N]``,
    target direction ``theta, phi`` ``[B]`` [rad]."""

    positions: torch.Tensor
    weights: torch.Tensor
    theta: torch.Tensor
    phi: torch.Tensor

    def to(self, dtype: torch.dtype) -> Tasks:
        return Tasks(*(t.to(dtype) for t in (self.positions, self.weights, self.theta, self.phi)))

    def head(self, count: int) -> Tasks:
        return Tasks(*(t[:count] for t in (self.positions, self.weights, self.theta, self.phi)))


def random_tasks(batch: int, agents: int, seed: int) -> Tasks:
    """Tasks drawn in float64 (cast later, so every dtype sees the same arrays)."""
    generator = torch.Generator().manual_seed(seed)

    def uniform(*shape: int) -> torch.Tensor:
        return torch.rand(*shape, generator=generator, dtype=torch.float64)

    low = torch.tensor(BOX_LOW, dtype=torch.float64)
    high = torch.tensor(BOX_HIGH, dtype=torch.float64)
    positions = low + (high - low) * uniform(batch, agents, 3)
    weights = uniform(batch, agents)
    theta = torch.acos(-uniform(batch))  # cos(theta) uniform in [-1, 0]: below the array
    phi = (2.0 * uniform(batch) - 1.0) * math.pi
    return Tasks(positions, weights, theta, phi)


def timings(function: Callable[[], torch.Tensor], warmup: int, repeats: int) -> list[float]:
    """Wall times [s] of ``repeats`` calls of ``function()`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return times


def quadrature(tasks: Tasks, grid: tuple[int, int]) -> torch.Tensor:
    return directivity_quadrature(
        tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA, *grid
    )


@dataclass(frozen=True)
class Refinement:
    """One quadrature grid evaluated on the refinement tasks."""

    grid: tuple[int, int]
    error: float
    """Largest relative error over the tasks against the float64 closed form."""
    seconds: float
    """Wall time of the quadrature of all the tasks at once [s]."""


def refine(
    tasks: Tasks, reference: torch.Tensor, levels: list[float], start: int, max_theta: int
) -> tuple[list[Refinement], dict[float, Refinement | None]]:
    """Refine ``(n_theta, n_phi = 2 n_theta)`` by sqrt(2) per axis until, for every level,
    two successive grids are within it of ``reference``; each level gets the coarser of the two
    (None if ``max_theta`` is passed first)."""
    log: list[Refinement] = []
    found: dict[float, Refinement | None] = dict.fromkeys(levels)
    n_theta = start
    while n_theta <= max_theta and None in found.values():
        grid = (n_theta, 2 * n_theta)
        begin = time.perf_counter()
        values = quadrature(tasks, grid).double()
        seconds = time.perf_counter() - begin
        error = float(((values - reference) / reference).abs().max())
        log.append(Refinement(grid, error, seconds))
        for level, hit in found.items():
            if hit is None and len(log) >= 2 and max(r.error for r in log[-2:]) < level:
                found[level] = log[-2]
        n_theta = round(n_theta * math.sqrt(2.0))
    return log, found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=4096, help="tasks per closed-form call")
    parser.add_argument("--agents", type=int, default=16, help="UAVs per task N")
    parser.add_argument("--repeats", type=int, default=20, help="timed closed-form calls")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--tol", type=float, default=1e-3, help="relative accuracy target")
    parser.add_argument(
        "--refine-tasks",
        type=int,
        default=3,
        help="tasks refined (and timed) together; the error is their maximum",
    )
    parser.add_argument(
        "--converged",
        action="store_true",
        help="also refine until two grids agree to tol / 100 (slow: ~minutes)",
    )
    parser.add_argument("--start-theta", type=int, default=256, help="coarsest n_theta")
    parser.add_argument("--max-theta", type=int, default=8192, help="finest n_theta tried")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dtype = torch.float32

    tasks64 = random_tasks(args.batch, args.agents, args.seed)
    tasks = tasks64.to(dtype)
    closed_times = timings(
        lambda: array_gain(tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA),
        warmup=3,
        repeats=args.repeats,
    )
    closed_s = statistics.median(closed_times)
    exact = array_gain(tasks64.positions, tasks64.weights, tasks64.theta, tasks64.phi, LAMBDA)
    single = array_gain(tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA)
    float32_error = float(((single.double() - exact) / exact).abs().max())
    closed_rate = args.batch / closed_s

    print(
        f"array gain, N={args.agents}, float32, {args.threads} thread(s), "
        f"100 m x 100 m x [100, 120] m box, lambda = {LAMBDA:.4f} m"
    )
    print(
        f"closed form: B={args.batch}, {args.repeats} calls: median {closed_s * 1e3:.2f} ms, "
        f"best {min(closed_times) * 1e3:.2f} ms (table: median); "
        f"float32 vs float64 max rel. error {float32_error:.1e}"
    )

    count = args.refine_tasks
    levels = [args.tol, args.tol / 100] if args.converged else [args.tol]
    print(
        f"\nquadrature refinement on {count} task(s) at once, error = max over them "
        f"against the float64 closed form"
    )
    print(f"{'n_theta':>8} {'n_phi':>7} {'directions':>11} {'rel. error':>11} {'seconds':>8}")
    few = tasks.head(count)
    quadrature(few, (16, 32))  # warm-up
    log, found = refine(few, exact[:count], levels, args.start_theta, args.max_theta)
    for step in log:
        (n_theta, n_phi) = step.grid
        print(
            f"{n_theta:>8} {n_phi:>7} {n_theta * n_phi:>11.2e} {step.error:>11.1e} "
            f"{step.seconds:>8.2f}"
        )

    rows = [("closed form (exact)", "-", 1, closed_s / args.batch, float32_error)]
    for level, hit in found.items():
        label = f"quadrature, {level:g} reached"
        if hit is None:
            print(f"{label}: not reached with n_theta <= {args.max_theta}")
            continue
        (again,) = timings(lambda grid=hit.grid: quadrature(few, grid), 0, 1)
        hit = Refinement(hit.grid, hit.error, min(hit.seconds, again))  # best of two timings
        rows.append(
            (
                label,
                f"{hit.grid[0]}x{hit.grid[1]}",
                hit.grid[0] * hit.grid[1],
                hit.seconds / count,
                hit.error,
            )
        )

    print(
        f"\n{'method':<26} {'grid':>10} {'dirs/gain':>10} {'gains/s':>10} {'time/gain':>10} "
        f"{'max rel.err':>11} {'slowdown':>11}"
    )
    for label, grid, directions, per_gain, error in rows:
        print(
            f"{label:<26} {grid:>10} {directions:>10.2e} {1.0 / per_gain:>10.3g} "
            f"{per_gain:>9.3g}s {error:>11.1e} {per_gain * closed_rate:>10,.0f}x"
        )
    verdict = "meets" if closed_rate >= 1e5 else "MISSES"
    print(
        f"\nclosed form: {closed_rate:,.0f} gains/s ({verdict} the 1e5 gains/s target); "
        f"quadrature time per gain = best of 2 timings of the {count} task(s) / {count}"
    )


if __name__ == "__main__":
    main()
