"""Rectified disparity back to the ORIGINAL (unrectified) left image, where RGB and DP live.

For each pixel (u, v) of the original left image we need the point of the rectified left image
that sees the same ray; there we sample the rectified disparity, and from it compute the 3-D
point and its depth along the original optical axis.

Two ways to find that rectified point:

* ``exact``: undistort (u, v) with the calibrated model, iterated to convergence
  (:func:`dcdp_capture.calib.rectify.rectify_points`), rotate by R1 and project with P1.
* ``sign``: the DCDP paper's approximation. Instead of inverting the distortion, apply the
  distortion model with its coefficients' signs flipped. It is a first-order inverse, so its error
  grows like k1² r⁵: about 0.4 px at k1 = 0.01 and 10 px at k1 = 0.05 in the corners of a 12 MP
  phone image (see :func:`sign_method_error`).

Depth: in the rectified frame Z_rect = f_rect · B / d; the 3-D point is rotated back by R1ᵀ and its
z is the depth along the original left axis (docs/design.md, Conventions).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from ..calib.rectify import rectify_points

Method = Literal["exact", "sign"]
_ROWS_PER_CHUNK = 256  # bounded memory at 12 MP


def _pixel_grid(width: int, y0: int, y1: int) -> np.ndarray:
    """Pixel centres of rows y0..y1-1 as an (N, 1, 2) float64 array (OpenCV's point layout)."""
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
    return np.stack([xs.ravel(), ys.ravel()], axis=-1)[:, None, :]


def _rectify_points_sign(points: np.ndarray, K: np.ndarray, D: np.ndarray, R1: np.ndarray, P1: np.ndarray) -> np.ndarray:
    """The paper's approximation: 'undistort' by distorting with negated coefficients."""
    Kinv = np.linalg.inv(K)
    n = points.shape[0]
    homog = np.concatenate([points[:, 0, :], np.ones((n, 1))], axis=1) @ Kinv.T  # distorted, normalised
    approx, _ = cv2.projectPoints(homog, np.zeros(3), np.zeros(3), np.eye(3), -np.asarray(D, np.float64))
    ray = np.concatenate([approx[:, 0, :], np.ones((n, 1))], axis=1) @ np.asarray(R1).T
    proj = ray @ np.asarray(P1)[:, :3].T
    return (proj[:, :2] / proj[:, 2:3])[:, None, :]


def original_to_rectified(
    size_wh: tuple[int, int], K: np.ndarray, D: np.ndarray, R1: np.ndarray, P1: np.ndarray, method: Method = "exact"
) -> tuple[np.ndarray, np.ndarray]:
    """Rectified-left coordinates of every original left pixel centre.

    Returns ``(map_x, map_y)``, each (H, W) float32, in rectified pixels. K, D are the left camera's
    full-resolution intrinsics; R1, P1 its rectification (calibration.json).
    """
    width, height = size_wh
    K, D, R1, P1 = (np.asarray(a, np.float64) for a in (K, D, R1, P1))
    map_x = np.empty((height, width), np.float32)
    map_y = np.empty((height, width), np.float32)
    for y0 in range(0, height, _ROWS_PER_CHUNK):
        y1 = min(height, y0 + _ROWS_PER_CHUNK)
        pts = _pixel_grid(width, y0, y1)
        if method == "exact":
            rect = rectify_points(pts[:, 0, :], K, D, R1, P1)[:, None, :]
        elif method == "sign":
            rect = _rectify_points_sign(pts, K, D, R1, P1)
        else:
            raise ValueError(f"unknown back-projection method {method!r}")
        map_x[y0:y1] = rect[:, 0, 0].reshape(y1 - y0, width)
        map_y[y0:y1] = rect[:, 0, 1].reshape(y1 - y0, width)
    return map_x, map_y


def sample_disparity(
    disparity_rect: np.ndarray, valid_rect: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, max_step_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Rectified disparity sampled at (map_x, map_y), without blending across depth edges.

    Bilinear where the four neighbours agree within ``max_step_px`` and are all valid, else the
    nearest neighbour (so a foreground edge never takes a depth halfway to the background).
    Returns (H, W) float32 disparity and a bool validity mask (False outside the rectified image).
    """
    h, w = disparity_rect.shape
    disp = np.where(valid_rect, disparity_rect, np.nan).astype(np.float32)
    x0, y0 = np.floor(map_x).astype(np.int64), np.floor(map_y).astype(np.int64)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 + 1 < w) & (y0 + 1 < h)
    x0c, y0c = np.clip(x0, 0, w - 2), np.clip(y0, 0, h - 2)
    fx, fy = (map_x - x0c).astype(np.float32), (map_y - y0c).astype(np.float32)
    d00, d01 = disp[y0c, x0c], disp[y0c, x0c + 1]
    d10, d11 = disp[y0c + 1, x0c], disp[y0c + 1, x0c + 1]
    corners = np.stack([d00, d01, d10, d11])
    with np.errstate(invalid="ignore"):  # a NaN corner makes the comparison False: nearest is used
        smooth = (corners.max(axis=0) - corners.min(axis=0)) <= max_step_px
    bilinear = (d00 * (1 - fx) + d01 * fx) * (1 - fy) + (d10 * (1 - fx) + d11 * fx) * fy
    xn = np.clip(np.rint(map_x).astype(np.int64), 0, w - 1)
    yn = np.clip(np.rint(map_y).astype(np.int64), 0, h - 1)
    nearest = disp[yn, xn]
    out = np.where(smooth, bilinear, nearest)
    valid = inside & np.isfinite(out) & (out > 0)
    return np.where(valid, out, 0.0).astype(np.float32), valid


def depth_along_original_axis(
    map_x: np.ndarray, map_y: np.ndarray, disparity: np.ndarray, valid: np.ndarray, R1: np.ndarray, P1: np.ndarray, baseline_mm: float
) -> np.ndarray:
    """Depth in metres along the ORIGINAL left optical axis; 0 where ``valid`` is False.

    Rectified point: Z_r = f·B/d, X_r = (x_r − cx)·Z_r/f, Y_r = (y_r − cy)·Z_r/fy; original point
    R1ᵀ·(X_r, Y_r, Z_r), whose z is returned.
    """
    P1 = np.asarray(P1, np.float64)
    f, fy, cx, cy = P1[0, 0], P1[1, 1], P1[0, 2], P1[1, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        z_r = np.where(valid, f * baseline_mm / 1000.0 / disparity, 0.0)
    x_r = (map_x - cx) * z_r / f
    y_r = (map_y - cy) * z_r / fy
    r = np.asarray(R1, np.float64)
    # z of R1ᵀ·X = third row of R1ᵀ = third column of R1
    z_o = r[0, 2] * x_r + r[1, 2] * y_r + r[2, 2] * z_r
    return np.where(valid, z_o, 0.0).astype(np.float32)


def sign_method_error(size_wh: tuple[int, int], K: np.ndarray, D: np.ndarray, R1: np.ndarray, P1: np.ndarray, step_px: int = 8) -> dict[str, float]:
    """How far the paper's approximation puts each pixel from the exact rectified point (px).

    Measured on a grid every ``step_px`` pixels (the maps are smooth): median, 95th percentile, max.
    """
    width, height = size_wh
    pts = np.stack(np.meshgrid(np.arange(0, width, step_px, dtype=np.float64), np.arange(0, height, step_px, dtype=np.float64)), -1)
    pts = pts.reshape(-1, 1, 2)
    K, D, R1, P1 = (np.asarray(a, np.float64) for a in (K, D, R1, P1))
    exact = rectify_points(pts[:, 0, :], K, D, R1, P1)[:, None, :]
    approx = _rectify_points_sign(pts, K, D, R1, P1)
    err = np.linalg.norm((exact - approx)[:, 0, :], axis=1)
    return {"median_px": float(np.median(err)), "p95_px": float(np.percentile(err, 95)), "max_px": float(err.max())}
