"""What every importer shares: depth-like files (PNG/NPY/PFM/EXR), resampling, the output shards.

EXR goes through OpenCV, whose OpenEXR codec is off unless ``OPENCV_IO_ENABLE_OPENEXR`` is set
before the codec's first use in the process (OpenCV caches the setting then; see
https://github.com/opencv/opencv/issues/21326). This module sets it (unless the user set it)
at import, before any EXR is touched; if the codec was already initialised off, reading an EXR
fails with a sentence that says so.

Output: ``write_shards`` writes ``DIR/NAME-000.h5, NAME-001.h5, ...`` (``samples_per_shard``
each) plus ``DIR/NAME.import.json``; ``existing_import`` tells a re-run with the same options
(skip) from one with other options (needs ``--force``).
"""

from __future__ import annotations

import os

EXR_ENV = "OPENCV_IO_ENABLE_OPENEXR"
os.environ.setdefault(EXR_ENV, "1")  # before cv2 decodes any EXR (see above)

import json  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Iterable, Iterator  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from ..errors import DcdpError  # noqa: E402
from ..fsutil import atomic_write_json  # noqa: E402
from ..imageio import read_image, read_pfm  # noqa: E402
from ..progress import Say  # noqa: E402

DEPTH_SUFFIXES = (".png", ".npy", ".pfm", ".exr", ".tif", ".tiff")
Sample = tuple[dict[str, np.ndarray], str, dict[str, Any]]  # (arrays, pair_id, meta)


class ImporterError(DcdpError):
    """A source that does not follow an importer's layout, or options that do not fit it."""


def read_map(path: Path) -> np.ndarray:
    """A one-channel map (H, W) with the file's dtype.

    NPY: a 2-D numeric array (or (H, W, 1)). PFM/TIFF/PNG: through imageio. EXR: through OpenCV;
    a 3-channel EXR gives its R channel (OpenCV's BGR index 2), as the Google DP data is read.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ImporterError(f"{path}: no such file.")
    if suffix == ".npy":
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise ImporterError(f"{path}: not a readable .npy array ({exc}).") from None
    elif suffix == ".exr":
        arr = _read_exr(path)
    elif suffix == ".pfm":
        arr = read_pfm(path)
    elif suffix in DEPTH_SUFFIXES:
        arr = read_image(path)
    else:
        raise ImporterError(f"{path}: unsupported depth file type '{suffix}' (use {', '.join(DEPTH_SUFFIXES)}).")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim != 2 or not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ImporterError(f"{path}: a depth or confidence map must be one numeric channel (got {arr.dtype}, shape {arr.shape}).")
    return arr


def read_depth_file(path: Path) -> np.ndarray:
    """A depth-like map as float32 (H, W), values as stored (integer PNGs are not rescaled)."""
    return read_map(path).astype(np.float32)


def read_confidence_file(path: Path) -> np.ndarray:
    """A confidence map as float32 in [0, 1]: integer files divided by their dtype's maximum."""
    raw = read_map(path)
    conf = raw / float(np.iinfo(raw.dtype).max) if np.issubdtype(raw.dtype, np.integer) else raw.astype(np.float64)
    if not np.isfinite(conf).all() or conf.min() < 0 or conf.max() > 1.0 + 1e-3:
        raise ImporterError(f"{path}: confidence must lie in [0, 1] (found {np.nanmin(conf):.3g}..{np.nanmax(conf):.3g}).")
    return np.clip(conf, 0.0, 1.0).astype(np.float32)


def _read_exr(path: Path) -> np.ndarray:
    try:
        arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        raise ImporterError(
            f"{path}: OpenCV's EXR codec is disabled in this process; set OPENCV_IO_ENABLE_OPENEXR=1 before starting it."
        ) from None
    if arr is None:
        raise ImporterError(f"{path}: not a readable EXR image (corrupt or truncated).")
    if arr.ndim == 3:
        arr = arr[..., 2] if arr.shape[2] >= 3 else arr[..., 0]
    return arr


def resize_to(img: np.ndarray, size_wh: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """Onto the output grid: area when shrinking, linear when enlarging, nearest for truth (never blends)."""
    if (img.shape[1], img.shape[0]) == tuple(size_wh):
        return img
    if nearest:
        flag = cv2.INTER_NEAREST
    else:
        flag = cv2.INTER_AREA if size_wh[0] < img.shape[1] else cv2.INTER_LINEAR
    return cv2.resize(img, tuple(size_wh), interpolation=flag)


def check_aspect(path: Path, shape_hw: tuple[int, int], grid_wh: tuple[int, int], what: str, tol: float = 0.02) -> None:
    """A file resampled onto the grid must have the grid's aspect ratio (within ``tol``)."""
    h, w = shape_hw
    if abs((w / h) / (grid_wh[0] / grid_wh[1]) - 1) > tol:
        raise ImporterError(f"{path}: this {what} is {w}x{h}, not the aspect ratio of the {grid_wh[0]}x{grid_wh[1]} grid.")


def scale_K(K: np.ndarray, from_wh: tuple[int, int], to_wh: tuple[int, int]) -> np.ndarray:
    """Intrinsics of a resampled grid (pixel centres stay pixel centres)."""
    sx, sy = to_wh[0] / from_wh[0], to_wh[1] / from_wh[1]
    out = np.array(K, dtype=np.float64).copy()
    out[0, 0] *= sx
    out[1, 1] *= sy
    out[0, 2] = (out[0, 2] + 0.5) * sx - 0.5
    out[1, 2] = (out[1, 2] + 0.5) * sy - 0.5
    return out


def shard_paths(out_dir: Path, name: str, count: int) -> list[Path]:
    return [Path(out_dir) / f"{name}-{i:03d}.h5" for i in range(count)]


def existing_import(out_dir: Path, name: str, record: dict[str, Any], force: bool, say: Say) -> dict[str, Any] | None:
    """The earlier summary if this import was done with the same options and its shards are sound."""
    from ..shards import verify_shard

    summary_path = Path(out_dir) / f"{name}.import.json"
    others = sorted(Path(out_dir).glob(f"{name}-[0-9][0-9][0-9].h5")) if Path(out_dir).is_dir() else []
    if force or not (others or summary_path.is_file()):
        return None
    if summary_path.is_file():
        old = json.loads(summary_path.read_text())
        shards = [Path(p) for p in old.get("shards", [])]
        if old.get("options") == record and shards and all(p.is_file() and not verify_shard(p) for p in shards):
            say(f"{out_dir}/{name}: already imported with these options (--force redoes it)")
            return {**old, "skipped": True}
    raise ImporterError(f"{out_dir}/{name} exists from another import; use --force to replace it, or another --out or --name.")


def write_shards(out_dir: Path, name: str, kind: str, size_hw: tuple[int, int], attrs: dict[str, Any],
                 samples: Iterable[Sample], samples_per_shard: int, optional: tuple[str, ...] = (),
                 say: Say | None = None) -> list[Path]:
    """Stream samples into ``NAME-NNN.h5`` shards of ``samples_per_shard``; stale higher-numbered ones are removed.

    An error on any sample removes every shard this call wrote, so an import is all or nothing.
    """
    from ..shards import ShardWriter

    say = say or (lambda _m: None)
    if samples_per_shard < 1:
        raise ImporterError(f"samples per shard must be at least 1 (got {samples_per_shard}).")
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    writer = None
    try:
        for arrays, pair_id, meta in samples:
            if writer is None or writer.count >= samples_per_shard:
                if writer is not None:
                    written.append(writer.close())
                path = shard_paths(out_dir, name, len(written) + 1)[-1]
                writer = ShardWriter(path, kind, size_hw, attrs, optional=optional)
            writer.add(arrays, pair_id, meta)
        if writer is None:
            raise ImporterError(f"no samples to import into {out_dir}/{name}.")
        written.append(writer.close())
        writer = None
    except BaseException:
        if writer is not None:
            writer.abort()
        for path in written:  # a failed import leaves none of its shards (a re-run then needs no --force)
            path.unlink(missing_ok=True)
        raise
    # a re-import with fewer samples (under --force) must not leave shards of the old one beside it
    for stale in sorted(Path(out_dir).glob(f"{name}-[0-9][0-9][0-9].h5")):
        if stale not in written:
            stale.unlink()
            say(f"  removed {stale.name} (left by an earlier, larger import)")
    return written


def write_summary(out_dir: Path, name: str, summary: dict[str, Any]) -> dict[str, Any]:
    atomic_write_json(Path(out_dir) / f"{name}.import.json", summary)
    return summary


def counted(items: Iterator[Sample], total: int, say: Say, every: int = 1) -> Iterator[Sample]:
    """Pass samples through, saying ``[i/total] pair_id`` on stderr."""
    for i, item in enumerate(items, 1):
        if i % every == 0 or i == total:
            say(f"  [{i}/{total}] {item[1]}: {100 * float(item[0]['mask'].mean()):.1f} % with truth")
        yield item
