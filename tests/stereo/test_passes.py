"""stereo/passes.py: how many network passes run side by side, by their costs, threads and memory."""

from __future__ import annotations

import pytest
import torch

from dcdp_capture.stereo import passes
from dcdp_capture.stereo.passes import all_at_once_time, longest_first_time, pass_workers, run_passes


def test_finishing_times_of_the_two_ways():
    assert all_at_once_time([1, 1, 1], 2) == pytest.approx(1.5)  # three equal passes share two cores
    assert all_at_once_time([1, 0.5, 0.5], 2) == pytest.approx(1.25)  # the plain pass ends alone on one core
    assert longest_first_time([1, 0.5, 0.5], 2) == pytest.approx(1.0)
    assert longest_first_time([1, 1, 1], 2) == pytest.approx(2.0)
    assert all_at_once_time([1, 0.5], 4) == pytest.approx(1.0)


def test_workers_follow_the_costs_the_threads_and_the_memory():
    assert pass_workers([1, 1, 1], 2) == 3  # equal passes: all at once
    assert pass_workers([1, 0.5, 0.5], 2) == 2  # cheap checks: the plain pass on one worker, the checks on the other
    assert pass_workers([1, 0.5, 0.5], 4) == 3
    assert pass_workers([1, 0.5], 2) == 2
    assert pass_workers([1, 1, 1], 1) == 1 and pass_workers([1], 8) == 1
    assert pass_workers([1, 1, 1], 2, memory_limit=1) == 1 and pass_workers([1, 0.5, 0.5], 4, memory_limit=2) == 2


def test_cheap_checks_run_on_two_workers_longest_first(monkeypatch):
    import threading
    import time

    monkeypatch.setattr(passes, "available_memory_bytes", lambda: None)
    order = []

    def job(name, seconds):
        def run():
            order.append((name, threading.current_thread().name, torch.get_num_threads()))
            time.sleep(seconds)
            return torch.tensor(float(len(name)))
        return run

    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        out = run_passes({"left": job("left", 0.2), "upside_down": job("upside_down", 0.05), "right": job("right", 0.05)},
                         torch.device("cpu"), 1.0, costs={"left": 1.0, "upside_down": 0.5, "right": 0.5})
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
    assert {k: float(v) for k, v in out.items()} == {"left": 4.0, "upside_down": 11.0, "right": 5.0}
    workers = {w for _, w, _ in order}
    assert len(workers) == 2 and all(n == 1 for _, _, n in order)
    # the two checks ran one after the other on the worker the plain pass left free
    assert [w for name, w, _ in order if name != "left"][0] == [w for name, w, _ in order if name != "left"][1]
