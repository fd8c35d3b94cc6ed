"""What every network of the package shares: ``--device`` (one parser, one error message) and the
parameter count the docs quote."""

from __future__ import annotations

import os

from .errors import DcdpError


def torch_device(name: str):
    """``cpu``, ``cuda``, ``cuda:1``, ``mps`` -> torch.device; absent CUDA or a bad name is a DcdpError."""
    import torch

    if name.startswith("cuda") and not torch.cuda.is_available():
        raise DcdpError(f"--device {name}: no CUDA device is available here (use --device cpu).")
    try:
        return torch.device(name)
    except RuntimeError:
        raise DcdpError(f"--device {name} is not a torch device name (cpu, cuda, cuda:1, mps).") from None


def count_parameters(module) -> int:
    """Trainable parameters of a torch module (what papers' "9.9 M" counts)."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def available_memory_bytes() -> int | None:
    """Memory the system can give a new allocation now: Linux's MemAvailable; elsewhere half the physical
    memory (a guess that errs low); None where neither can be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (AttributeError, OSError, ValueError):
        return None
