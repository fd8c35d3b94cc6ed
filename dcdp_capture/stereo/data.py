"""Training data sources behind one spec string, and the deterministic batch sampler.

``--data`` is ``synth[:FAMILY,...][@LO,HI]`` (procedural pairs on the simulator's renderer;
LO,HI: the nearest depth's disparity as a fraction of the width), ``sceneflow:PATH`` or
``folder:PATH``; several may be joined with ``+`` (sampled in proportion to 1:1).
A batch is a pure function of (seed, step): sample j of step s draws its source, index and
augmentation from ``np.random.default_rng([seed, s, j])``, so a resumed run sees exactly
the batches an uninterrupted one would.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch

from ..errors import DcdpError
from .augment import AugmentConfig, augment


class Source(Protocol):
    def __len__(self) -> int: ...

    def load(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]: ...


def open_source(spec: str, size: tuple[int, int] | None = None) -> list[Source]:
    """Parse a --data spec into sources. ``size`` (w, h) is the synthetic render size."""
    sources: list[Source] = []
    for part in spec.split("+"):
        kind, _, path = part.partition(":")
        if kind == "synth":
            from .synth import SynthSource

            sources.append(SynthSource(size=size or (512, 384), options=path or None))
        elif kind == "sceneflow" and path:
            from .sceneflow import sceneflow

            sources.append(sceneflow(path))
        elif kind == "folder" and path:
            from .sceneflow import folder

            sources.append(folder(path))
        else:
            raise DcdpError(f"unknown training data '{part}' (use synth, sceneflow:PATH or folder:PATH).")
    return sources


def make_batch(
    sources: list[Source], seed: int, step: int, batch: int, aug: AugmentConfig
) -> dict[str, torch.Tensor]:
    """Batch ``step``: left/right (B, 3, h, w), disp (B, 1, h, w), valid (B, 1, h, w) bool."""
    out: dict[str, list[np.ndarray]] = {"left": [], "right": [], "disp": [], "valid": []}
    for j in range(batch):
        rng = np.random.default_rng([seed, step, j])
        src = sources[int(rng.integers(len(sources)))]
        sample = src.load(int(rng.integers(len(src))))
        left, right, disp, valid = augment(*sample, rng, aug)
        out["left"].append(left.transpose(2, 0, 1))
        out["right"].append(right.transpose(2, 0, 1))
        out["disp"].append(disp[None])
        out["valid"].append(valid[None])
    return {k: torch.from_numpy(np.ascontiguousarray(np.stack(v))) for k, v in out.items()}
