"""Classical fallback and comparison: OpenCV StereoSGBM + WLS filtering (opencv-contrib).

OpenCV's SGBM leaves the left band x < numDisparities without an answer (it only searches
matches that stay inside the right image for every candidate disparity). Both views are
therefore padded on the left by the search range (constant black) and the result cropped, so a
pixel of that band gets its disparity whenever its true match lies inside the right image; where
it does not, the left-right check fails and the confidence says so.

The raw SGBM map still has holes (occlusions, textureless areas); the WLS filter (Min et
al. 2014, guided by the left image, with the right-view matcher for its left-right check)
fills most of them edge-aware. What is left is filled from the background side of each row
(occlusions belong to the farther surface), so the output is dense and finite. Confidence
is the WLS filter's own left-right map, 0 at filled pixels.
"""

from __future__ import annotations

import cv2
import numpy as np

# bumped whenever a change alters the output (build-gt's resume keys hold it): 2 = the left padding
REVISION = 2


def _rgb8(img: np.ndarray) -> np.ndarray:
    """Any image -> (H, W, 3) uint8 (SGBM's cost and the WLS guide both use colour)."""
    a = np.asarray(img)
    if a.dtype == np.uint16:
        a = (a / 257.0).round().astype(np.uint8)
    elif a.dtype != np.uint8:
        a = (np.clip(a, 0, 1) * 255).round().astype(np.uint8)
    return np.ascontiguousarray(np.repeat(a[..., None], 3, axis=2) if a.ndim == 2 else a[..., :3])


def fill_holes_background(disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) disparity with holes -> dense: each hole takes the smaller (farther) of its row neighbours.

    A row with no valid pixel takes the nearest valid row's values (or 0 for an empty map).
    """
    h, w = disp.shape
    idx = np.where(valid, np.arange(w)[None, :], -1)
    left_idx = np.maximum.accumulate(idx, axis=1)  # last valid at or before x
    idx_r = np.where(valid, np.arange(w)[None, :], w)
    right_idx = np.minimum.accumulate(idx_r[:, ::-1], axis=1)[:, ::-1]  # first valid at or after x
    rows = np.arange(h)[:, None]
    big = np.float32(np.inf)
    lv = np.where(left_idx >= 0, disp[rows, np.clip(left_idx, 0, w - 1)], big)
    rv = np.where(right_idx < w, disp[rows, np.clip(right_idx, 0, w - 1)], big)
    out = np.where(valid, disp, np.minimum(lv, rv)).astype(np.float32)
    bad_rows = ~np.isfinite(out).all(axis=1)
    if bad_rows.all():
        return np.zeros_like(out)
    if bad_rows.any():
        good = np.flatnonzero(~bad_rows)
        nearest = good[np.abs(np.flatnonzero(bad_rows)[:, None] - good[None, :]).argmin(axis=1)]
        out[bad_rows] = out[nearest]
    return out


def sgbm_disparity(
    left: np.ndarray,
    right: np.ndarray,
    max_disp: int = 256,
    *,
    block_size: int = 3,
    wls: bool = True,
    wls_lambda: float = 8000.0,
    wls_sigma: float = 1.5,
) -> tuple[np.ndarray, np.ndarray]:
    """left, right (H, W[, 3]) -> (disparity (H, W) float32 >= 0 dense, confidence (H, W) in [0, 1]).

    The parameters are those of OpenCV's disparity_filtering sample (window 3, P1 = 24·w²,
    P2 = 96·w², 3-way SGBM, WLS lambda 8000 and sigma 1.5), not tuned on any benchmark.
    """
    num = int(np.ceil(max(16, max_disp) / 16.0) * 16)  # SGBM wants a multiple of 16
    gl, gr = (cv2.copyMakeBorder(_rgb8(img), 0, 0, num, 0, cv2.BORDER_CONSTANT, value=(0, 0, 0)) for img in (left, right))
    matcher = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=num,
        blockSize=block_size,
        P1=24 * block_size * block_size,  # 8 and 32 x channels (3), as OpenCV advises
        P2=96 * block_size * block_size,
        preFilterCap=63,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    raw_left = matcher.compute(gl, gr)  # int16, 16 x disparity, < 0 where invalid
    if wls:
        right_matcher = cv2.ximgproc.createRightMatcher(matcher)
        raw_right = right_matcher.compute(gr, gl)
        filt = cv2.ximgproc.createDisparityWLSFilter(matcher)
        filt.setLambda(wls_lambda)
        filt.setSigmaColor(wls_sigma)
        filtered = filt.filter(raw_left, gl, disparity_map_right=raw_right)
        conf = filt.getConfidenceMap().astype(np.float32) / 255.0
        disp = filtered.astype(np.float32) / 16.0
        valid = disp > 0
    else:
        disp = raw_left.astype(np.float32) / 16.0
        valid = raw_left >= 0
        conf = valid.astype(np.float32)
    disp, valid, conf = disp[:, num:], valid[:, num:], conf[:, num:]  # drop the padding
    disp = fill_holes_background(np.where(valid, disp, 0).astype(np.float32), valid)
    conf = np.where(valid, np.clip(conf, 0.0, 1.0), 0.0).astype(np.float32)
    return np.clip(disp, 0.0, float(num)).astype(np.float32), conf
