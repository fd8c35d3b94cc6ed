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
