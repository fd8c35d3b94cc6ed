"""Residual vertical misalignment of rectified scene pairs, and drift through a session.

After rectification a true correspondence lies on the same row of both images. For each
scene pair, SIFT features are matched (Lowe's ratio test) in the rectified pair at a working
scale; the vertical offsets dy = y_left − y_right (full-resolution px) of the matches, with
gross mismatches removed by a median/MAD gate, are their distribution. A pair whose RMS dy
(its fitted affine field, see :func:`systematic_dy`) exceeds the threshold is misaligned; a trend of the median dy across the session (the rig can
shift between shots) is drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

SEARCH_DY_PX = 24.0  # matches further off-row than this (full-res px) are not correspondences
RATIO = 0.75


@dataclass
class PairResidual:
    pair_id: str
    n_matches: int
    median_dy_px: float
    rms_dy_px: float  # raw, matching noise included
    systematic_dy_px: float  # RMS of the fitted affine dy field: the misalignment itself
    mad_dy_px: float
    p05_dy_px: float
    p95_dy_px: float
    points: np.ndarray = field(repr=False)  # (M, 2) left rectified positions, full-res px
    dy: np.ndarray = field(repr=False)  # (M,) vertical offsets, full-res px

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in ("pair_id", "n_matches", "median_dy_px", "rms_dy_px", "systematic_dy_px", "mad_dy_px", "p05_dy_px", "p95_dy_px")}


def _gray8(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
    if img.dtype != np.uint8:
        img = cv2.normalize(img.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return img


def pair_residual(pair_id: str, left_rect: np.ndarray, right_rect: np.ndarray, scale: float = 0.5) -> PairResidual:
    """Match features in a rectified pair ((H, W[, 3]) each); offsets in full-resolution px."""
    imgs = [_gray8(i) for i in (left_rect, right_rect)]
    if scale != 1.0:
        imgs = [cv2.resize(i, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for i in imgs]
    sift = cv2.SIFT_create(nfeatures=4000)
    kl, dl = sift.detectAndCompute(imgs[0], None)
    kr, dr = sift.detectAndCompute(imgs[1], None)
    pts_l, pts_r = np.zeros((0, 2)), np.zeros((0, 2))
    if dl is not None and dr is not None and len(kl) >= 2 and len(kr) >= 2:
        knn = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2)
        good = [m[0] for m in knn if len(m) == 2 and m[0].distance < RATIO * m[1].distance]
        # back to full-res pixel coordinates (pixel-centre rule of INTER_AREA resizing)
        to_full = lambda p: (np.asarray(p, np.float64) + 0.5) / scale - 0.5  # noqa: E731
        pts_l = to_full([kl[m.queryIdx].pt for m in good]).reshape(-1, 2)
        pts_r = to_full([kr[m.trainIdx].pt for m in good]).reshape(-1, 2)
    dy = pts_l[:, 1] - pts_r[:, 1]
    # rectified matches sit at positive disparity, near the same row
    keep = (np.abs(dy) < SEARCH_DY_PX) & (pts_l[:, 0] - pts_r[:, 0] > -2.0)
    pts_l, dy = pts_l[keep], dy[keep]
    if dy.size >= 5:
        med = np.median(dy)
        mad = 1.4826 * np.median(np.abs(dy - med))
        keep = np.abs(dy - med) <= max(4.0 * mad, 0.5)
        pts_l, dy = pts_l[keep], dy[keep]
    if dy.size == 0:
        nan = float("nan")
        return PairResidual(pair_id, 0, nan, nan, nan, nan, nan, nan, pts_l, dy)
    med = float(np.median(dy))
    return PairResidual(
        pair_id, int(dy.size), med, float(np.sqrt(np.mean(dy**2))), systematic_dy(pts_l, dy, left_rect.shape[1::-1]),
        float(1.4826 * np.median(np.abs(dy - med))), float(np.percentile(dy, 5)), float(np.percentile(dy, 95)),
        pts_l, dy,
    )


def fit_dy_field(pts: np.ndarray, dy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Least-squares coefficients (a, b, c) of dy ≈ a + b·(x/w − ½) + c·(y/h − ½) over (M, 2) points.

    A shifted rig shows as an offset (a), a roll as a slope along x (b), a focal-length
    mismatch as a slope along y (c); normalised coordinates keep the system well conditioned.
    """
    w, h = size
    A = np.column_stack([np.ones_like(dy), pts[:, 0] / w - 0.5, pts[:, 1] / h - 0.5])
    coef, *_ = np.linalg.lstsq(A, dy, rcond=None)
    return coef


def dy_field(coef: np.ndarray, xs: np.ndarray, ys: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The fitted field of :func:`fit_dy_field` at pixel positions (xs, ys) (broadcast)."""
    w, h = size
    return coef[0] + coef[1] * (xs / w - 0.5) + coef[2] * (ys / h - 0.5)


def systematic_dy(pts: np.ndarray, dy: np.ndarray, size: tuple[int, int]) -> float:
    """RMS over the image of the affine field dy ≈ a + b·x + c·y fitted to the matches.

    The per-match localisation noise averages out of the fit, so this, not the raw RMS, says
    whether the rows are misaligned. Evaluated on a grid over the whole image so that where the
    features happen to lie does not matter.
    """
    w, h = size
    if dy.size < 6:
        return float(np.sqrt(np.mean(dy**2)))
    gx, gy = np.meshgrid(np.linspace(0, w, 9), np.linspace(0, h, 9))
    field = dy_field(fit_dy_field(pts, dy, size), gx, gy, size)
    return float(np.sqrt(np.mean(field**2)))


def assess(residuals: list[PairResidual], max_misalignment_px: float, drift_px: float) -> dict[str, Any]:
    """Flags for a session's pairs (in capture order): misaligned pairs, drift of the median dy.

    Drift: a least-squares line through the pairs' median dy against their order; if it moves
    by more than ``drift_px`` across the session, the pairs whose median dy differs by more than
    ``drift_px`` from the first third's are flagged (those shot after the rig moved).
    """
    valid = [r for r in residuals if r.n_matches > 0]
    misaligned = {r.pair_id: r.systematic_dy_px for r in valid if r.systematic_dy_px > max_misalignment_px}
    no_matches = [r.pair_id for r in residuals if r.n_matches == 0]
    out: dict[str, Any] = {
        "max_misalignment_px": max_misalignment_px,
        "drift_threshold_px": drift_px,
        "misaligned": misaligned,
        "no_matches": no_matches,
        "drift": False,
        "drift_px": 0.0,
        "drift_pairs": {},
    }
    if len(valid) >= 3:
        order = np.arange(len(valid), dtype=float)
        med = np.array([r.median_dy_px for r in valid])
        slope = np.polyfit(order, med, 1)[0]
        change = float(slope * (len(valid) - 1))
        out["drift_px"] = change
        if abs(change) > drift_px:
            out["drift"] = True
            ref = float(np.median(med[: max(1, len(valid) // 3)]))
            out["drift_reference_dy_px"] = ref
            out["drift_pairs"] = {r.pair_id: float(r.median_dy_px - ref) for r in valid if abs(r.median_dy_px - ref) > drift_px}
    return out
