"""Independent network passes (plain, left-right, upside-down) on a CPU: how many side by side.

Passes on one thread each beat the same passes one after the other on two threads by 8-9 % at
2000x1500 (docs/build-gt.md): much of a pass is small convolutions and elementwise work that a
second intra-op thread speeds up less than a second pass does. The passes need not cost the same:
build-gt's check passes run without the network's 1/2 level at half a plain pass's cost ([gt]
check_half_level), and then three passes all at once on two cores leave one core idle at the end,
while two workers, the plain pass on one and the checks one after the other on the other, keep both
busy. :func:`pass_workers` picks whichever of the two finishes first by the passes' relative costs.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Sequence

import torch

from ..devices import available_memory_bytes

# one pass's peak memory per pixel it holds: 2.16 GB of process for a 2000x1500 pass (2026-12-18, less the
# ~0.3 GB the process holds before it), rounded up
PASS_BYTES_PER_PIXEL = 700


def all_at_once_time(costs: Sequence[float], cores: int) -> float:
    """Finishing time of every pass started together on ``cores`` shared equally (a pass uses at most one)."""
    remaining, t = sorted(costs), 0.0
    while remaining:
        rate = min(1.0, cores / len(remaining))
        step = remaining[0] / rate
        t += step
        remaining = [c - step * rate for c in remaining[1:]]
    return t


def longest_first_time(costs: Sequence[float], workers: int) -> float:
    """Finishing time of ``workers`` one-core workers taking the passes longest first."""
    loads = [0.0] * workers
    for c in sorted(costs, reverse=True):
        loads[loads.index(min(loads))] += c
    return max(loads)


def pass_workers(costs: Sequence[float], threads: int, memory_limit: int | None = None) -> int:
    """How many passes to run side by side: all of them (sharing the threads) or one per thread
    (longest first), whichever finishes first; fewer if ``memory_limit`` (passes the free memory holds)
    says so; 1 with a single thread."""
    n = len(costs)
    if threads < 2 or n < 2:
        return 1
    workers = n if n <= threads or all_at_once_time(costs, threads) < longest_first_time(costs, threads) else threads
    return max(1, min(workers, memory_limit if memory_limit is not None else workers))


def run_passes(passes: dict[str, Callable[[], torch.Tensor]], device: torch.device, pass_pixels: float,
               costs: dict[str, float] | None = None) -> dict[str, torch.Tensor]:
    """Run independent network passes; on a CPU with torch threads and memory to spare, side by side.

    ``costs``: each pass's time relative to the others (default: equal), ``passes`` in the order to
    start them (the longest first). The threads torch has are shared out among the workers for their
    duration (at least one each). Each pass holds its own activations, PASS_BYTES_PER_PIXEL for each
    of the ``pass_pixels`` it runs at once, so no more run together than the free memory holds.
    """
    threads = torch.get_num_threads()
    if device.type != "cpu":
        return {name: run() for name, run in passes.items()}
    free = available_memory_bytes()
    fits = None if free is None else int(free // (PASS_BYTES_PER_PIXEL * pass_pixels))
    workers = pass_workers([(costs or {}).get(name, 1.0) for name in passes], threads, fits)
    if workers < 2:
        return {name: run() for name, run in passes.items()}
    torch.set_num_threads(max(1, threads // workers))
    try:
        with ThreadPoolExecutor(workers, thread_name_prefix="dcdp-pass") as pool:
            futures = {name: pool.submit(run) for name, run in passes.items()}
            return {name: f.result() for name, f in futures.items()}
    finally:
        torch.set_num_threads(threads)
