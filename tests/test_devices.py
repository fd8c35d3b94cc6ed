"""devices.py: the device parser's sentences and the free-memory reading the stereo passes are sized by."""

from __future__ import annotations

import sys

import pytest

from dcdp_capture.devices import available_memory_bytes, torch_device
from dcdp_capture.errors import DcdpError


def test_device_names_and_their_errors():
    assert torch_device("cpu").type == "cpu"
    with pytest.raises(DcdpError, match="not a torch device name"):
        torch_device("gpu0")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="MemAvailable is Linux's")
def test_available_memory_is_what_the_kernel_reports():
    with open("/proc/meminfo") as f:
        total_kb = next(int(line.split()[1]) for line in f if line.startswith("MemTotal:"))
    free = available_memory_bytes()
    assert free is not None and 0 < free <= total_kb * 1024


def test_without_meminfo_half_the_physical_memory(monkeypatch):
    import builtins
    import os

    real_open = builtins.open

    def no_meminfo(path, *args, **kwargs):
        if str(path) == "/proc/meminfo":
            raise FileNotFoundError(path)
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", no_meminfo)
    assert available_memory_bytes() == os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
