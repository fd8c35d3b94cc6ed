"""Render procedural pairs to a folder once (left/, right/, disp/ PFM), for `--data folder:PATH`.

Rendering costs about as much CPU as a training step, so long runs render once and reuse
the pairs; ``meta/NNNNNN.json`` records each scene's seed, family, focal length and baseline.
A pair whose three files exist is skipped, so an interrupted run resumes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..errors import DcdpError
from ..fsutil import atomic_write_json, provenance
from ..imageio import write_image
from .synth import FAMILIES, NEAR_DISP_FRAC, render_pair


def write_synth_folder(out: Path, count: int, size: tuple[int, int], families: list[str], seed: int,
                       supersample: int = 2, progress: Callable[[str], None] = print,
                       near_disp_frac: tuple[float, float] = NEAR_DISP_FRAC) -> tuple[int, int]:
    """Returns (written, skipped). Pair k uses scene seed ``seed + k`` and family ``families[k % n]``."""
    bad = [f for f in families if f not in FAMILIES]
    if bad:
        raise DcdpError(f"unknown synthetic family '{bad[0]}' (known: {', '.join(FAMILIES)}).")
    out = Path(out)
    written = skipped = 0
    for k in range(count):
        name = f"{seed + k:06d}"
        files = (out / "left" / f"{name}.png", out / "right" / f"{name}.png", out / "disp" / f"{name}.pfm")
        if all(p.exists() for p in files):
            skipped += 1
            continue
        fam = families[k % len(families)]
        pair = render_pair(seed + k, fam, size, supersample, near_disp_frac=near_disp_frac)
        write_image(files[0], pair.left)
        write_image(files[1], pair.right)
        write_image(files[2], pair.disp)
        atomic_write_json(out / "meta" / f"{name}.json", {**pair.meta, "provenance": provenance()})
        written += 1
        if written % 10 == 0 or k == count - 1:
            progress(f"synth {k + 1}/{count} ({fam})")
    return written, skipped
