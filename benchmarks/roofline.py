"""The machine's own limits, measured in the same run as a benchmark so that its figures survive
a noisy, shared machine: a batched matmul's FLOP rate and a large copy's memory bandwidth.

A benchmark prints its measured time next to ``work / limit`` (the time the work would take at
the limit); their ratio says how far from the machine's limit the code runs (1 = at the limit).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch
from torch.utils.flop_counter import FlopCounterMode

__all__ = ["clock", "median_seconds", "matmul_flops_per_s", "copy_bytes_per_s", "count_flops"]


def clock(device: torch.device | str = "cpu") -> Callable[[], float]:
    """The timer of a benchmark on ``device``: this thread's CPU time on CPU with one torch
    thread (CPU-seconds, which other processes on a busy machine do not inflate), wall time
    otherwise."""
    if torch.device(device).type == "cpu" and torch.get_num_threads() == 1:
        return time.thread_time
    return time.perf_counter


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def median_seconds(work: Callable[[], object], device: torch.device, repeats: int = 20) -> float:
    """Median time (:func:`clock`) of ``work()`` over ``repeats`` calls after two warm-up
    calls [s]."""
    now = clock(device)
    for _ in range(2):
        work()
    times = []
    for _ in range(repeats):
        _synchronize(device)
        start = now()
        work()
        _synchronize(device)
        times.append(now() - start)
    return sorted(times)[len(times) // 2]


def matmul_flops_per_s(
    shape: tuple[int, int, int, int] = (16, 200, 64, 64),
    device: torch.device | str = "cpu",
    dtype: torch.dtype = torch.float32,
) -> float:
    """FLOP/s of ``torch.bmm`` on ``[b, m, k] @ [b, k, n]`` with ``shape = (b, m, k, n)``.

    The default is the learners' own shape (16 agents' 64-unit layers on 200 samples).
    """
    device = torch.device(device)
    b, m, k, n = shape
    x = torch.rand(b, m, k, device=device, dtype=dtype)
    w = torch.rand(b, k, n, device=device, dtype=dtype)
    repeats = 10
    seconds = median_seconds(lambda: [torch.bmm(x, w) for _ in range(repeats)], device)
    return 2.0 * b * m * k * n * repeats / seconds


def copy_bytes_per_s(n_bytes: int, device: torch.device | str = "cpu") -> float:
    """Bytes/s read plus written by copying a float32 tensor of ``n_bytes`` into a new one."""
    device = torch.device(device)
    source = torch.rand(max(n_bytes // 4, 1), device=device)
    seconds = median_seconds(lambda: source.clone(), device)
    return 2.0 * source.numel() * 4 / seconds


def count_flops(work: Callable[[], object]) -> int:
    """Matmul FLOPs of one call of ``work()`` (torch's FLOP counter: mm, bmm, addmm, ...)."""
    counter = FlopCounterMode(display=False)
    with counter:
        work()
    return counter.get_total_flops()
