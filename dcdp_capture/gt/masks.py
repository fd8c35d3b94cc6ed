"""Manual masks: read what an operator drew in any editor, write ``masks/NNNN.png``.

Contract (docs/design.md): ``masks/NNNN.png`` is uint8 at the left RGB image's full, uncropped
resolution; non-zero = exclude from the ground truth. build-gt hashes the mask into the pair's
key, so importing a new mask rebuilds that pair on the next run.

What counts as "drawn" in an imported file (any size; resized nearest to the left image):

* grey PNG: non-zero;
* colour PNG: the maximum over its colour channels is non-zero;
* PNG with alpha: when the alpha is not uniformly opaque the strokes are on a transparent layer,
  so alpha > 0 (the colour of transparent pixels means nothing, and black strokes count too);
  a fully opaque alpha channel is ignored and the colour rule applies.

Export (overlays to draw on, a contact sheet) is in :mod:`dcdp_capture.gt.mask_export`.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import ImageReadError, SessionError
from ..fsutil import atomic_write_json, provenance, sha256_file
from ..imageio import read_image, write_image
from ..locks import writes_session
from ..progress import Say
from ..session import Session

MASK_NAME = re.compile(r"^(\d{4})(?:_mask)?$", re.IGNORECASE)
EXPORT_NAME = re.compile(r"^(\d{4}_overlay|contact_sheet)$", re.IGNORECASE)  # what `masks export` writes
ASPECT_TOLERANCE = 0.02  # a mask of another shape was drawn on something else (e.g. a crop)
LOG_NAME = "import_log.json"


def drawn_pixels(img: np.ndarray) -> np.ndarray:
    """(H, W) bool "exclude" from an image as read (grey, RGB or RGBA, 8 or 16 bit); see module doc."""
    if img.ndim == 2:
        return img > 0
    if img.ndim == 3 and img.shape[2] in (2, 4):
        alpha = img[..., -1]
        opaque = np.iinfo(img.dtype).max if img.dtype.kind == "u" else 1.0
        if alpha.min() < opaque:
            return alpha > 0
        img = img[..., :-1]
    return img.max(axis=2) > 0


def left_size(session: Session, pair_id: str) -> tuple[int, int]:
    """(W, H) of the pair's left RGB image (the mask contract's resolution)."""
    path = session.find_image("scenes", "left", pair_id)
    if path is None:
        raise SessionError(f"scene pair {pair_id} has no left image in {session.rel(session.image_dir('scenes', 'left'))}.")
    img = read_image(path)
    return img.shape[1], img.shape[0]


def _candidates(src: Path) -> tuple[dict[str, Path], list[str], list[str]]:
    """Mask files by pair id, problems (names that cannot be right), and ignored files."""
    masks: dict[str, Path] = {}
    problems, ignored = [], []
    for path in sorted(p for p in src.iterdir() if p.is_file()):
        stem, suffix = path.stem, path.suffix.lower()
        if EXPORT_NAME.match(stem) or path.name == "export.json":
            ignored.append(path.name)
            continue
        m = MASK_NAME.match(stem)
        if m and suffix in (".jpg", ".jpeg"):
            problems.append(f"{path.name} is a JPEG (save masks as PNG: JPEG noise would exclude stray pixels)")
        elif m and suffix == ".png":
            if m.group(1) in masks:
                problems.append(f"pair {m.group(1)} has two mask files ({masks[m.group(1)].name}, {path.name})")
            masks[m.group(1)] = path
        else:
            ignored.append(path.name)
    return masks, problems, ignored


def _load(path: Path, size: tuple[int, int]) -> np.ndarray:
    """An imported file as the contract's uint8 mask (0 / 255) of (W, H) = size."""
    exclude = drawn_pixels(read_image(path)).astype(np.uint8)
    h, w = exclude.shape
    if abs((w / h) / (size[0] / size[1]) - 1.0) > ASPECT_TOLERANCE:
        raise SessionError(
            f"{path.name} is {w}x{h}, not the shape of the {size[0]}x{size[1]} left image (draw on the exported overlay)"
        )
    if (w, h) != size:
        exclude = cv2.resize(exclude, size, interpolation=cv2.INTER_NEAREST)
    return exclude * np.uint8(255)


@writes_session("masks import")
def import_masks(session: Session, src: str | Path, *, force: bool = False, progress: Say | None = None) -> dict[str, Any]:
    """Check every mask file in ``src`` first; import them only if none has a problem.

    Unknown pair ids, unreadable or mis-shaped files and conflicts with existing masks (without
    ``force``) stop the import before anything is written. Identical re-imports are no-ops. A mask
    replaced with ``force`` is kept under masks/replaced/. Returns a JSON-ready summary.
    """
    say = progress or (lambda _m: None)
    src = Path(src)
    if not src.is_dir():
        raise SessionError(f"mask folder {src} does not exist (or is not a folder).")
    masks, problems, ignored = _candidates(src)
    if not masks and not problems:
        raise SessionError(f"{src} holds no mask files (name them NNNN.png or NNNN_mask.png after the pair id).")
    known = set(session.complete_pairs("scenes")) | session.pair_ids_on_disk("scenes", "left")
    ready: dict[str, np.ndarray] = {}
    unchanged: list[str] = []
    for pid, path in masks.items():
        if pid not in known:
            problems.append(f"{path.name} names pair {pid}, which is not a scene pair of this session")
            continue
        try:
            mask = _load(path, left_size(session, pid))
        except (ImageReadError, SessionError) as exc:
            problems.append(str(exc).rstrip("."))
            continue
        target = session.mask_path(pid)
        if target.exists():
            try:
                old = read_image(target)
            except ImageReadError:
                old = None
            if old is not None and old.shape[:2] == mask.shape and np.array_equal(drawn_pixels(old), mask > 0):
                unchanged.append(pid)
                continue
            if not force:
                problems.append(f"{session.rel(target)} already exists with other content (--force replaces it)")
                continue
        ready[pid] = mask
    if problems:
        raise SessionError(f"nothing imported from {src}: " + "; ".join(problems) + ".")
    log_path = session.masks_dir / LOG_NAME
    log = _read_log(log_path)
    warnings = []
    for pid, mask in ready.items():
        target = session.mask_path(pid)
        if target.exists():  # only with force: keep the old one, nothing is deleted
            keep = session.masks_dir / "replaced" / f"{pid}-{time.strftime('%Y%m%dT%H%M%S')}.png"
            keep.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(target, keep)
        write_image(target, mask)
        share = float((mask > 0).mean())
        if share >= 0.98:
            warnings.append(f"mask {pid} excludes {100 * share:.0f}% of the image (was the overlay itself saved as the mask?)")
        log[pid] = {"source": str(masks[pid].resolve()), "source_sha256": sha256_file(masks[pid]), "excluded_pct": round(100 * share, 2),
                    "provenance": provenance()}
        say(f"  masks/{pid}.png <- {masks[pid].name} ({100 * share:.1f}% excluded)")
    if ready:
        atomic_write_json(log_path, log)
    for w in warnings:
        say(f"warning: {w}")
    return {"imported": sorted(ready), "unchanged": sorted(unchanged), "ignored": ignored, "warnings": warnings,
            "next": "run `dcdp build-gt` to rebuild the pairs whose mask changed" if ready else None}


def _read_log(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
