"""Array-gain throughput: the exact closed form against the sphere quadrature it replaces.

The closed form ``G = (sum I)^2 / (I^T S I)`` costs O(N^2) per task. The quadrature reference
(:func:`uavcb.physics.directivity_quadrature`) needs a grid fine enough for a 100 m array
(k L ~ 50 rad/m x 141 m ~ 7000 rad, so thousands of nodes per axis). This script

1. times the closed form on B random tasks (positions uniform in the paper's
   100 m x 100 m x [100, 120] m box, weights uniform in [0, 1], directions uniform on the lower
   hemisphere), after a warm-up;
2. refines (n_theta, n_phi = 2 n_theta) on one task by a factor sqrt(2) per axis until two
   successive grids are within ``--tol`` of the closed form (float64 reference), and goes on until
   two successive grids are within ``tol / 100`` (the grid where the quadrature has converged
   rather than met the tolerance by a lucky cancellation of aliasing errors);
3. times the quadrature at both grids on a few tasks and extrapolates the time per gain.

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


def seconds_per_call(function: Callable[[], torch.Tensor], warmup: int, repeats: int) -> float:
    """Median wall time of ``function()`` over ``repeats`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def quadrature(tasks: Tasks, grid: tuple[int, int]) -> torch.Tensor:
    return directivity_quadrature(
        tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA, *grid
    )


def refine(task: Tasks, reference: float, tol: float, start: int, max_theta: int):
    """Grids ``(n_theta, 2 n_theta)`` growing by sqrt(2) per axis, with their relative errors.

    Returns the refinement log and the first grids at which two successive refinements are
    within ``tol`` and within ``tol / 100`` of ``reference`` (None if ``max_theta`` is reached).
    """
    log: list[tuple[tuple[int, int], float, float]] = []
    found: dict[float, tuple[int, int] | None] = {tol: None, tol / 100: None}
    n_theta = start
    while n_theta <= max_theta and found[tol / 100] is None:
        grid = (n_theta, 2 * n_theta)
        begin = time.perf_counter()
        value = float(quadrature(task, grid)[0])
        log.append((grid, abs(value - reference) / reference, time.perf_counter() - begin))
        for level in found:
            if found[level] is None and len(log) >= 2 and max(e for _, e, _ in log[-2:]) < level:
                found[level] = log[-2][0]
        n_theta = round(n_theta * math.sqrt(2.0))
    return log, found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=4096, help="tasks per closed-form call")
    parser.add_argument("--agents", type=int, default=16, help="UAVs per task N")
    parser.add_argument("--repeats", type=int, default=20, help="timed closed-form calls")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--tol", type=float, default=1e-3, help="relative accuracy target")
    parser.add_argument("--quad-tasks", type=int, default=2, help="tasks timed per quadrature")
    parser.add_argument("--start-theta", type=int, default=256, help="coarsest n_theta")
    parser.add_argument("--max-theta", type=int, default=8192, help="finest n_theta tried")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dtype = torch.float32

    tasks64 = random_tasks(args.batch, args.agents, args.seed)
    tasks = tasks64.to(dtype)
    closed_s = seconds_per_call(
        lambda: array_gain(tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA),
        warmup=3,
        repeats=args.repeats,
    )
    exact = array_gain(tasks64.positions, tasks64.weights, tasks64.theta, tasks64.phi, LAMBDA)
    single = array_gain(tasks.positions, tasks.weights, tasks.theta, tasks.phi, LAMBDA)
    float32_error = float(((single.double() - exact) / exact).abs().max())
    closed_rate = args.batch / closed_s

    print(f"array gain, N={args.agents}, float32, {args.threads} thread(s), 100 m x 100 m x "
          f"[100, 120] m box, lambda = {LAMBDA:.4f} m")
    print(f"closed form: B={args.batch}, median of {args.repeats} calls = {closed_s * 1e3:.2f} ms,"
          f" float32 vs float64 max rel. error {float32_error:.1e}")

    print(f"\nrefinement on one task (reference: closed form in float64 = {float(exact[0]):.6f})")
    print(f"{'n_theta':>8} {'n_phi':>7} {'directions':>11} {'rel. error':>11} {'seconds':>8}")
    log, found = refine(tasks.head(1), float(exact[0]), args.tol, args.start_theta,
                        args.max_theta)
    for (n_theta, n_phi), error, seconds in log:
        print(f"{n_theta:>8} {n_phi:>7} {n_theta * n_phi:>11.2e} {error:>11.1e} {seconds:>8.2f}")

    rows = [("closed form (exact)", "-", 1, closed_s / args.batch, float32_error)]
    for level, label in ((args.tol, f"quadrature, {args.tol:g} reached"),
                         (args.tol / 100, f"quadrature, converged {args.tol / 100:g}")):
        grid = found[level]
        if grid is None:
            print(f"\n{label}: not reached with n_theta <= {args.max_theta}")
            continue
        few = tasks.head(args.quad_tasks)
        seconds = seconds_per_call(lambda few=few, grid=grid: quadrature(few, grid), 0, 1)
        values = quadrature(tasks.head(args.quad_tasks), grid).double()
        error = float(((values - exact[: args.quad_tasks]) / exact[: args.quad_tasks]).abs().max())
        rows.append((label, f"{grid[0]}x{grid[1]}", grid[0] * grid[1],
                     seconds / args.quad_tasks, error))

    print(f"\n{'method':<30} {'grid':>11} {'dirs/gain':>10} {'gains/s':>12} {'time/gain':>10} "
          f"{'max rel. err':>12} {'slowdown':>10}")
    for label, grid, directions, per_gain, error in rows:
        print(f"{label:<30} {grid:>11} {directions:>10.2e} {1.0 / per_gain:>12,.3g} "
              f"{per_gain:>9.3g}s {error:>12.1e} {per_gain * closed_rate:>9,.0f}x")
    verdict = "meets" if closed_rate >= 1e5 else "MISSES"
    print(f"\nclosed form: {closed_rate:,.0f} gains/s ({verdict} the 1e5 gains/s target); "
          f"quadrature timed on {args.quad_tasks} task(s) per grid, errors over those tasks")


if __name__ == "__main__":
    main()
