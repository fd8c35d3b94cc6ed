"""``dcdp import rgbd-folder``: images + depth (or inverse depth) matched by file stem -> ``rgbd`` shards.

Layout::

    SRC/<image_dir>/STEM.png|jpg|jpeg|tif|tiff        RGB (8-bit; 16-bit is scaled to 8)
    SRC/<depth_dir>/STEM.png|npy|pfm|exr|tif|tiff      depth (or inverse depth), one channel
    SRC/<confidence_dir>/STEM.*                        optional confidence in [0, 1] (integers by dtype max)

Stored ``inv_depth`` = 1 / (value · depth_scale) in 1/m, or value · depth_scale with ``inverse``;
``mask`` = finite, > 0 and inside [min_depth_m, max_depth_m] (and confidence > 0). The grid is the
image's own size (or ``size``); depth is nearest-resampled onto it, never blended.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..fsutil import provenance
from ..imageio import read_image
from .common import (
    DEPTH_SUFFIXES,
    ImporterError,
    Sample,
    Say,
    check_aspect,
    counted,
    existing_import,
    read_confidence_file,
    read_depth_file,
    resize_to,
    scale_K,
    write_shards,
    write_summary,
)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff")


@dataclass(frozen=True)
class RgbdFolderOptions:
    image_dir: str = "rgb"
    depth_dir: str = "depth"
    confidence_dir: str | None = None
    depth_scale: float = 1.0  # stored value x scale = metres (or 1/m with inverse)
    inverse: bool = False
    min_depth_m: float = 0.0
    max_depth_m: float = math.inf
    size: tuple[int, int] | None = None  # (w, h); None = the first image's own
    intrinsics: tuple[float, float, float, float] | None = None  # fx, fy, cx, cy at the images' own size
    samples_per_shard: int = 500


@dataclass(frozen=True)
class RgbdItem:
    stem: str
    image: Path
    depth: Path
    confidence: Path | None


def _by_stem(folder: Path, suffixes: tuple[str, ...], what: str) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in suffixes:
            if p.stem in out:
                raise ImporterError(f"{folder}: two {what} files for '{p.stem}' ({out[p.stem].name}, {p.name}); keep one.")
            out[p.stem] = p
    return out


def find_items(src: Path, opts: RgbdFolderOptions) -> list[RgbdItem]:
    """Every image with its depth (and confidence) of the same stem; one clear error for a wrong layout."""
    if not src.is_dir():
        raise ImporterError(f"{src}: no such folder.")
    dirs = {"image": src / opts.image_dir, "depth": src / opts.depth_dir}
    if opts.confidence_dir:
        dirs["confidence"] = src / opts.confidence_dir
    for what, d in dirs.items():
        if not d.is_dir():
            raise ImporterError(f"{src}: no {what} folder '{d.name}' (name it with --{what}-dir).")
    images = _by_stem(dirs["image"], IMAGE_SUFFIXES, "image")
    if not images:
        raise ImporterError(f"{dirs['image']}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder.")
    depths = _by_stem(dirs["depth"], DEPTH_SUFFIXES, "depth")
    confs = _by_stem(dirs["confidence"], DEPTH_SUFFIXES, "confidence") if opts.confidence_dir else {}
    items = []
    for stem, image in images.items():
        if stem not in depths:
            raise ImporterError(f"{image}: no depth file {opts.depth_dir}/{stem}.* ({', '.join(DEPTH_SUFFIXES)}) for it.")
        if opts.confidence_dir and stem not in confs:
            raise ImporterError(f"{image}: no confidence file {opts.confidence_dir}/{stem}.* for it.")
        items.append(RgbdItem(stem, image, depths[stem], confs.get(stem)))
    orphans = sorted(set(depths) - set(images))
    if orphans:
        raise ImporterError(f"{dirs['depth']}: depth file '{orphans[0]}' has no image of the same stem in {opts.image_dir}/.")
    return items


def read_rgb(path: Path) -> np.ndarray:
    img = read_image(path)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise ImporterError(f"{path}: an image must be RGB or grey (got shape {img.shape}).")
    img = img[..., :3]
    if img.dtype == np.uint16:
        img = (img.astype(np.float32) / 257.0 + 0.5).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise ImporterError(f"{path}: an image must be 8- or 16-bit (got {img.dtype}).")
    return np.ascontiguousarray(img)


def to_inv_depth(raw: np.ndarray, opts: RgbdFolderOptions) -> tuple[np.ndarray, np.ndarray]:
    """(inv_depth in 1/m, valid) from stored values; see the module docstring."""
    v = raw.astype(np.float64) * opts.depth_scale
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = v if opts.inverse else 1.0 / v
        depth = 1.0 / inv
    valid = np.isfinite(inv) & (inv > 0) & (depth >= opts.min_depth_m) & (depth <= opts.max_depth_m)
    return np.where(valid, inv, 0.0).astype(np.float32), valid


def _samples(items: list[RgbdItem], opts: RgbdFolderOptions, grid_wh: tuple[int, int]) -> Iterator[Sample]:
    for it in items:
        rgb = read_rgb(it.image)
        raw = read_depth_file(it.depth)
        check_aspect(it.depth, raw.shape, grid_wh, "depth map")
        check_aspect(it.image, rgb.shape[:2], grid_wh, "image")
        inv, valid = to_inv_depth(raw, opts)
        mask = resize_to(valid.astype(np.uint8), grid_wh, nearest=True)
        sample = {"rgb": resize_to(rgb, grid_wh), "inv_depth": resize_to(inv, grid_wh, nearest=True)}
        if it.confidence is not None:
            craw = read_confidence_file(it.confidence)
            check_aspect(it.confidence, craw.shape, grid_wh, "confidence map")
            conf = resize_to(craw, grid_wh, nearest=True)
            sample["confidence"] = conf.astype(np.float16)
            mask = mask & (conf > 0)
        sample["mask"] = mask.astype(np.uint8)
        meta = {"files": {k: str(getattr(it, k)) for k in ("image", "depth", "confidence") if getattr(it, k)},
                "image_size": [rgb.shape[1], rgb.shape[0]], "depth_size": [raw.shape[1], raw.shape[0]]}
        yield sample, it.stem, meta


def import_rgbd_folder(src: Path, out_dir: Path, opts: RgbdFolderOptions, name: str | None = None, force: bool = False,
                       progress: Say | None = None) -> dict[str, Any]:
    """Write ``out_dir/NAME-NNN.h5`` (kind rgbd) and ``NAME.import.json``; returns the summary."""
    say = progress or (lambda _m: None)
    if not opts.depth_scale > 0:
        raise ImporterError(f"the depth scale must be positive (got {opts.depth_scale}).")
    if not 0 <= opts.min_depth_m < opts.max_depth_m:
        raise ImporterError(f"the depth range {opts.min_depth_m}..{opts.max_depth_m} m is empty.")
    src = Path(src)
    items = find_items(src, opts)
    name = name or src.resolve().name
    record = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()}
    record["max_depth_m"] = str(opts.max_depth_m) if math.isinf(opts.max_depth_m) else opts.max_depth_m
    old = existing_import(out_dir, name, record, force, say)
    if old is not None:
        return old
    first = read_rgb(items[0].image)
    own_wh = (first.shape[1], first.shape[0])
    grid_wh = tuple(opts.size) if opts.size else own_wh
    if opts.intrinsics:
        fx, fy, cx, cy = opts.intrinsics
        K, known = scale_K(np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]), own_wh, grid_wh), True
    else:
        K, known = np.zeros((3, 3)), False
    attrs = {"source": f"rgbd-folder:{src.resolve()}", "session": name, "K": K, "K_known": known,
             "depth_scale": float(opts.depth_scale), "depth_inverse": bool(opts.inverse),
             "provenance": provenance(), "import_options": json.dumps(record)}
    say(f"import rgbd-folder: {len(items)} images from {src} onto {grid_wh[0]}x{grid_wh[1]}")
    optional = ("confidence",) if opts.confidence_dir else ()
    shards = write_shards(out_dir, name, "rgbd", (grid_wh[1], grid_wh[0]), attrs,
                          counted(_samples(items, opts, grid_wh), len(items), say), opts.samples_per_shard, optional, say)
    summary = {"shards": [str(p) for p in shards], "kind": "rgbd", "samples": len(items), "size": list(grid_wh),
               "K_known": known, "options": record, "skipped": False}
    return write_summary(out_dir, name, summary)
