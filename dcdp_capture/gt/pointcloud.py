"""A coloured point cloud of one built ground-truth sample, in the ORIGINAL left camera frame.

The sample lives on the cropped DP grid of the original (distorted) left image; its intrinsics
``K_out`` (out/pairs/NNNN.npz, the shards' ``K``) are the left camera's K scaled by s_dp with the
pixel-centre rule and shifted by the crop (:meth:`dcdp_capture.gt.resample.DpGrid.intrinsics`).
Distortion coefficients act on normalised coordinates, so they do not change with the scale:
undistorting an output pixel with (K_out, D_left) gives the same ray as undistorting the
full-resolution pixel it came from with (K_left, D_left). With (x, y) that ray's normalised
coordinates and Z = 1 / inv_depth the depth along the optical axis, the point is Z·(x, y, 1).

Output: binary little-endian PLY, ``x y z`` float32 metres + ``red green blue`` uint8.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..calib.session_stage import load_calibration
from ..errors import SessionError
from ..fsutil import atomic_path, outputs, provenance
from ..session import Session

PLY_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def pixel_rays(width: int, height: int, K: np.ndarray, D: np.ndarray, step: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Normalised undistorted coordinates of every ``step``-th pixel centre of a (W, H) grid.

    Returns ``(rays, (ys, xs))``: rays (h', w', 2) float64, and the pixel rows / columns sampled.
    """
    xs, ys = np.arange(0, width, step), np.arange(0, height, step)
    gx, gy = np.meshgrid(xs.astype(np.float64), ys.astype(np.float64))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)[:, None, :]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)  # converged at k1 ≈ 0.05 (build-gt.md)
    und = cv2.undistortPointsIter(pts, np.asarray(K, np.float64), np.asarray(D, np.float64), None, None, crit)
    return und.reshape(len(ys), len(xs), 2), (ys, xs)


def sample_points(inv_depth: np.ndarray, mask: np.ndarray, rgb: np.ndarray, K: np.ndarray, D: np.ndarray, step: int = 1) -> np.ndarray:
    """Valid pixels of one sample -> structured (N,) array of PLY_DTYPE (metres, left camera frame).

    inv_depth (H, W) float32 1/m, mask (H, W) uint8 (1 = valid), rgb (H, W, 3) uint8, K the sample
    grid's intrinsics, D the left camera's distortion (OpenCV order).
    """
    h, w = inv_depth.shape
    rays, (ys, xs) = pixel_rays(w, h, K, D, step)
    sub = np.ix_(ys, xs)
    inv, ok = inv_depth[sub], (mask[sub] > 0) & (inv_depth[sub] > 0) & np.isfinite(inv_depth[sub])
    z = 1.0 / inv[ok]
    out = np.empty(int(ok.sum()), PLY_DTYPE)
    out["x"], out["y"], out["z"] = rays[ok][:, 0] * z, rays[ok][:, 1] * z, z
    colours = rgb[sub][ok]
    out["red"], out["green"], out["blue"] = colours[:, 0], colours[:, 1], colours[:, 2]
    return out


def write_ply(path: str | Path, points: np.ndarray, comments: list[str] = ()) -> None:
    """Binary little-endian PLY of a PLY_DTYPE array, written atomically."""
    lines = ["ply", "format binary_little_endian 1.0"]
    lines += ["comment " + " ".join(c.split()) for c in comments]  # one line each
    lines += [f"element vertex {len(points)}", "property float x", "property float y", "property float z",
              "property uchar red", "property uchar green", "property uchar blue", "end_header"]
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(lines) + "\n").encode("ascii", "replace"))
            fh.write(points.astype(PLY_DTYPE, copy=False).tobytes())


def read_ply(path: str | Path) -> np.ndarray:
    """Read back a file of :func:`write_ply` (this layout only)."""
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0 or b"binary_little_endian" not in data[:end]:
        raise SessionError(f"{path} is not a binary little-endian PLY file.")
    count = int(re.search(rb"element vertex (\d+)", data[:end]).group(1))
    return np.frombuffer(data, PLY_DTYPE, count=count, offset=end + len(b"end_header\n"))


def load_built_sample(session: Session, pair_id: str) -> dict[str, Any]:
    """out/pairs/NNNN.npz of a built pair: sample arrays and ``K_out``; clear error when absent."""
    if not re.fullmatch(r"\d{4}", pair_id):
        raise SessionError(f"'{pair_id}' is not a pair id (four digits, e.g. 0001).")
    path = session.pairs_dir / f"{pair_id}.npz"
    if not path.exists():
        known = [p.stem for p in outputs(session.pairs_dir, "*.npz")]
        hint = f" (built pairs: {', '.join(known[:10])}{' ...' if len(known) > 10 else ''})" if known else ""
        raise SessionError(f"pair {pair_id} of {session.root} is not built{hint}; run `dcdp build-gt` first.")
    try:
        with np.load(path) as data:
            return {"K_out": data["K_out"], **{k: data[f"sample_{k}"] for k in ("inv_depth", "mask", "rgb")}}
    except (OSError, KeyError, ValueError) as exc:
        raise SessionError(f"{path} is damaged ({exc}); run `dcdp build-gt --force`.") from None


def pair_pointcloud(session: Session, pair_id: str, out: str | Path, step: int = 1) -> dict[str, Any]:
    """Write the PLY of one built pair; returns a JSON-ready summary (point count, depth range)."""
    if step < 1:
        raise SessionError(f"--step must be at least 1 (got {step}).")
    sample = load_built_sample(session, pair_id)
    pts = sample_points(sample["inv_depth"], sample["mask"], sample["rgb"], sample["K_out"], load_calibration(session).D_left, step)
    prov = provenance({"pair": session.pairs_dir / f"{pair_id}.npz", "calibration": session.calibration_path})
    comments = [f"dcdp pointcloud of {session.name} pair {pair_id}: metres, original left camera frame (x right, y down, z forward)",
                "provenance " + json.dumps(prov, sort_keys=True)]
    write_ply(out, pts, comments)
    z = pts["z"]
    return {"pair_id": pair_id, "out": str(out), "points": int(len(pts)), "step": step,
            "z_min_m": float(z.min()) if len(z) else None, "z_median_m": float(np.median(z)) if len(z) else None,
            "z_max_m": float(z.max()) if len(z) else None}

