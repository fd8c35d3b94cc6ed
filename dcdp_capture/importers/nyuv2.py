"""``dcdp import nyuv2``: the labeled NYU Depth v2 file (``nyu_depth_v2_labeled.mat``) -> ``rgbd`` shards.

The file is MATLAB v7.3, i.e. HDF5, read with h5py. MATLAB stores arrays column-major, so h5py
sees every array with its axes reversed: the MATLAB ``images`` (480 x 640 x 3 x 1449, uint8) reads
as ``(1449, 3, 640, 480)`` = (N, C, W, H), ``depths`` (480 x 640 x 1449, metres, in-painted) as
``(1449, 640, 480)`` = (N, W, H); ``rawDepths`` (the same layout, 0 = no reading) is used with
``raw_depth``. Sample i is ``images[i].transpose(2, 1, 0)`` (H, W, 3) and ``depths[i].T`` (H, W).

Split: the official one is a separate file, ``splits.mat`` (MATLAB v5: ``trainNdxs`` 795 and
``testNdxs`` 654 one-based indices), read with scipy. Crop ``eigen``: rows 44..470, columns
40..600 (0-based, 427 x 561), the valid region of the toolbox's ``get_projection_mask.m`` /
``crop_image.m`` that Eigen et al. evaluate on (outside it the RGB has the projection's white
border). Intrinsics: the toolbox's ``camera_params.m`` RGB camera, shifted by the crop.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np

from ..fsutil import provenance
from .common import ImporterError, Sample, Say, counted, existing_import, resize_to, scale_K, write_shards, write_summary

NYU_HW = (480, 640)
EIGEN_CROP = (44, 471, 40, 601)  # y0, y1, x0, x1 (0-based, end-exclusive)
NYU_K = np.array([[5.1885790117450188e02, 0, 3.2558244941119034e02],
                  [0, 5.1946961112127485e02, 2.5373616633400465e02], [0, 0, 1.0]])


@dataclass(frozen=True)
class NyuOptions:
    split: str = "all"  # all | train | test (train/test need splits)
    splits: str | None = None  # path of splits.mat
    crop: str = "eigen"  # eigen | none
    raw_depth: bool = False  # rawDepths (holes = no truth) instead of the in-painted depths
    max_depth_m: float = 10.0
    size: tuple[int, int] | None = None  # (w, h) after the crop
    limit: int | None = None
    samples_per_shard: int = 500


def open_labeled(path: Path, raw_depth: bool) -> tuple[h5py.File, str]:
    """The open file and the depth dataset's name; one clear sentence for anything else."""
    if not path.is_file():
        raise ImporterError(f"{path}: no such file.")
    if not h5py.is_hdf5(path):
        raise ImporterError(f"{path}: not a MATLAB v7.3 (HDF5) file; the labeled NYU Depth v2 file nyu_depth_v2_labeled.mat is one.")
    f = h5py.File(path, "r")
    depth_name = "rawDepths" if raw_depth else "depths"
    try:
        _check_layout(path, f, depth_name)
    except ImporterError:
        f.close()
        raise
    return f, depth_name


def _check_layout(path: Path, f: h5py.File, depth_name: str) -> None:
    for name in ("images", depth_name):
        if name not in f:
            raise ImporterError(f"{path}: no '{name}' dataset; this is not the labeled NYU Depth v2 file.")
    images, depths = f["images"], f[depth_name]
    n = images.shape[0]
    if images.ndim != 4 or images.shape[1] != 3 or images.dtype != np.uint8:
        raise ImporterError(f"{path}: 'images' is {images.dtype} {images.shape}, not uint8 (N, 3, W, H) as MATLAB v7.3 stores 480x640x3xN.")
    if depths.shape != (n, images.shape[2], images.shape[3]):
        raise ImporterError(f"{path}: '{depth_name}' is {depths.shape}, not (N, W, H) = {(n, images.shape[2], images.shape[3])} like 'images'.")


def split_indices(opts: NyuOptions, n: int) -> list[int]:
    """0-based sample indices of the chosen split, in file order."""
    if opts.split == "all":
        return list(range(n))
    if opts.split not in ("train", "test"):
        raise ImporterError(f"split '{opts.split}' is not known (use all, train or test).")
    if not opts.splits:
        raise ImporterError(f"the '{opts.split}' split needs the official splits.mat (pass it with --splits).")
    import scipy.io

    path = Path(opts.splits)
    try:
        mat = scipy.io.loadmat(path)
    except (OSError, ValueError, NotImplementedError) as exc:
        raise ImporterError(f"{path}: not a readable MATLAB splits file ({exc}).") from None
    key = f"{opts.split}Ndxs"
    if key not in mat:
        raise ImporterError(f"{path}: no '{key}' in this file; the official splits.mat holds trainNdxs and testNdxs.")
    one_based = np.asarray(mat[key]).astype(np.int64).ravel()
    if one_based.size == 0 or one_based.min() < 1 or one_based.max() > n:
        raise ImporterError(f"{path}: '{key}' holds indices outside 1..{n} (MATLAB's one-based indices of this file).")
    return sorted(int(i) - 1 for i in one_based)


def _samples(f: h5py.File, depth_name: str, idx: list[int], opts: NyuOptions, grid_wh: tuple[int, int]) -> Iterator[Sample]:
    y0, y1, x0, x1 = EIGEN_CROP if opts.crop == "eigen" else (0, f["images"].shape[3], 0, f["images"].shape[2])
    for i in idx:
        rgb = np.ascontiguousarray(f["images"][i].transpose(2, 1, 0)[y0:y1, x0:x1])  # (C, W, H) -> (H, W, C)
        depth = np.ascontiguousarray(f[depth_name][i].T[y0:y1, x0:x1]).astype(np.float64)
        valid = np.isfinite(depth) & (depth > 0) & (depth <= opts.max_depth_m)
        with np.errstate(divide="ignore"):
            inv = np.where(valid, 1.0 / np.where(valid, depth, 1.0), 0.0).astype(np.float32)
        sample = {"rgb": resize_to(rgb, grid_wh), "inv_depth": resize_to(inv, grid_wh, nearest=True),
                  "mask": resize_to(valid.astype(np.uint8), grid_wh, nearest=True)}
        yield sample, f"{i + 1:04d}", {"index_1based": i + 1, "split": opts.split, "depth": depth_name}


def import_nyuv2(src: Path, out_dir: Path, opts: NyuOptions, name: str | None = None, force: bool = False,
                 progress: Say | None = None) -> dict[str, Any]:
    """Write ``out_dir/NAME-NNN.h5`` (kind rgbd) and ``NAME.import.json``; returns the summary."""
    say = progress or (lambda _m: None)
    if opts.crop not in ("eigen", "none"):
        raise ImporterError(f"crop '{opts.crop}' is not known (use eigen or none).")
    src = Path(src)
    name = name or f"nyuv2-{opts.split}"
    record = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()}
    f, depth_name = open_labeled(src, opts.raw_depth)
    with f:
        n, w, h = f["images"].shape[0], f["images"].shape[2], f["images"].shape[3]
        if opts.crop == "eigen" and (h, w) != NYU_HW:
            raise ImporterError(f"{src}: images are {w}x{h}; the eigen crop is defined on NYU's 640x480 (use --crop none).")
        idx = split_indices(opts, n)[: opts.limit] if opts.limit else split_indices(opts, n)
        old = existing_import(out_dir, name, record, force, say)
        if old is not None:
            return old
        y0, y1, x0, x1 = EIGEN_CROP if opts.crop == "eigen" else (0, h, 0, w)
        crop_wh = (x1 - x0, y1 - y0)
        grid_wh = tuple(opts.size) if opts.size else crop_wh
        K = NYU_K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        attrs = {"source": f"nyuv2:{src.resolve()}", "session": name, "K": scale_K(K, crop_wh, grid_wh), "K_known": True,
                 "crop_px": [x0, y0, x1 - x0, y1 - y0], "split": opts.split, "depth_dataset": depth_name,
                 "provenance": provenance(), "import_options": json.dumps(record)}
        say(f"import nyuv2: {len(idx)} of {n} images ({opts.split}) from {src} onto {grid_wh[0]}x{grid_wh[1]}")
        shards = write_shards(out_dir, name, "rgbd", (grid_wh[1], grid_wh[0]), attrs,
                              counted(_samples(f, depth_name, idx, opts, grid_wh), len(idx), say, every=50),
                              opts.samples_per_shard, (), say)
    summary = {"shards": [str(p) for p in shards], "kind": "rgbd", "samples": len(idx), "size": list(grid_wh),
               "split": opts.split, "crop_px": [x0, y0, x1 - x0, y1 - y0], "options": record, "skipped": False}
    return write_summary(out_dir, name, summary)
