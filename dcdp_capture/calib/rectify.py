"""Intrinsics from calibration scale to full resolution, stereo rectification, remap maps.

Resizing by s with INTER_AREA maps x_small = (x_full + 0.5)·s − 0.5 (docs/design.md), so a camera
calibrated on resized images has, at full resolution, fx' = fx/s, cx' = (cx + 0.5)/s − 0.5,
and the same distortion coefficients (they act on normalised coordinates). Rectification is
computed from these full-resolution matrices and the maps are made at full resolution from
them: upsampling half-resolution maps would interpolate the distortion model and shift the
pixel grid by half a pixel.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import SessionError
from ..fsutil import atomic_path


def scale_intrinsics(K: np.ndarray, s: float) -> np.ndarray:
    """(3, 3) K at calibration scale ``s`` -> K at full resolution."""
    K = np.asarray(K, dtype=np.float64)
    out = K.copy()
    out[0, 0], out[1, 1] = K[0, 0] / s, K[1, 1] / s
    out[0, 1] = K[0, 1] / s
    out[0, 2] = (K[0, 2] + 0.5) / s - 0.5
    out[1, 2] = (K[1, 2] + 0.5) / s - 0.5
    return out


@dataclass
class Rectification:
    """stereoRectify output at full resolution (shapes as OpenCV returns them)."""

    R1: np.ndarray  # (3, 3)
    R2: np.ndarray
    P1: np.ndarray  # (3, 4)
    P2: np.ndarray  # (3, 4); P2[0, 3] = -f_rect_px * baseline_mm
    Q: np.ndarray  # (4, 4)
    size: tuple[int, int]  # rectified (w, h)
    roi_left: tuple[int, int, int, int]  # valid pixels (x, y, w, h)
    roi_right: tuple[int, int, int, int]

    @property
    def f_rect_px(self) -> float:
        return float(self.P1[0, 0])


def rectify(
    K1: np.ndarray, D1: np.ndarray, K2: np.ndarray, D2: np.ndarray,
    size: tuple[int, int], R: np.ndarray, T: np.ndarray, *, alpha: float = 0.0,
) -> Rectification:
    """``cv2.stereoRectify`` with zero disparity at infinity; ``alpha`` 0 keeps valid pixels only."""
    R1, R2, P1, P2, Q, roi1, roi2 = cv2.stereoRectify(
        K1, D1, K2, D2, size, R, np.asarray(T, np.float64).reshape(3, 1),
        flags=cv2.CALIB_ZERO_DISPARITY, alpha=alpha, newImageSize=size,
    )
    return Rectification(R1, R2, P1, P2, Q, tuple(size), tuple(roi1), tuple(roi2))


def rectify_maps(
    K: np.ndarray, D: np.ndarray, R_rect: np.ndarray, P: np.ndarray, size: tuple[int, int], *, fixed_point: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Maps for ``cv2.remap`` from the rectified (w, h) grid into the original image.

    Fixed point (``CV_16SC2``): map1 (h, w, 2) int16 integer coordinates, map2 (h, w) uint16
    interpolation-table index (1/32 px); about twice as fast to remap as float maps.
    Float (``CV_32FC1``): map1, map2 (h, w) float32 x and y.
    """
    m1type = cv2.CV_16SC2 if fixed_point else cv2.CV_32FC1
    return cv2.initUndistortRectifyMap(K, D, R_rect, P, size, m1type)


def save_maps(path: str | os.PathLike, left: tuple[np.ndarray, np.ndarray], right: tuple[np.ndarray, np.ndarray], **meta) -> None:
    """Write ``maps_full.npz`` atomically: left_map1, left_map2, right_map1, right_map2 + meta."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:  # a file object, so numpy does not append '.npz' to the name
            np.savez(
                fh, left_map1=left[0], left_map2=left[1], right_map1=right[0], right_map2=right[1],
                **{k: np.asarray(v) for k, v in meta.items()},
            )


def load_maps(path: str | os.PathLike) -> dict[str, np.ndarray]:
    path = Path(path)
    try:
        with np.load(path) as data:
            maps = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise SessionError(f"{path} is missing; run `dcdp calibrate` first.") from None
    except (OSError, ValueError) as exc:
        raise SessionError(f"{path} is not a readable maps file ({exc}); rerun `dcdp calibrate --force`.") from None
    for key in ("left_map1", "left_map2", "right_map1", "right_map2"):
        if key not in maps:
            raise SessionError(f"{path} lacks '{key}'; rerun `dcdp calibrate --force`.")
    return maps


def remap(img: np.ndarray, map1: np.ndarray, map2: np.ndarray) -> np.ndarray:
    """Rectify one image (any channels, dtype kept) with bilinear interpolation."""
    return cv2.remap(img, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def rectify_points(pts: np.ndarray, K: np.ndarray, D: np.ndarray, R_rect: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(N, 2) original-image pixels -> (N, 2) rectified pixels (exact, via undistortPoints)."""
    pts = np.asarray(pts, np.float64).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    return cv2.undistortPointsIter(pts, K, D, R_rect, P, crit).reshape(-1, 2)
