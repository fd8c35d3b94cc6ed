"""Take out a scene pair's residual vertical offset before stereo.

A phone rig moves a little between calibration and scene shots (and calibration is never
perfect), so rectified rows can be off by a pixel or two. The network tolerates a few pixels
(it is trained with vertical jitter), SGBM does not (on the real motorcycle pair its bad-2 goes
from 8.6 % to 12.4 % at 1 px, 32.7 % at 2 px: docs/stereo.md). The rectify stage's measurement
(calib/residual.py: SIFT matches in the rectified pair, gross mismatches gated, an affine field
dy ≈ a + b·x + c·y fitted) gives the offset; the right view is resampled along its columns by that
field, so every match lands on its left row. Columns do not move: the disparity found is the
disparity of the original rectified pair, and nothing downstream changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..calib.residual import dy_field, fit_dy_field, pair_residual

MIN_MATCHES = 30  # fewer matches than this: the fit is not trusted and the pair is left as it is


@dataclass(frozen=True)
class RowOffset:
    """The fitted field in full-resolution px (dy = y_left - y_right of a correspondence)."""

    coef: tuple[float, float, float]  # see calib.residual.fit_dy_field
    n_matches: int
    rms_px: float  # RMS of the field over the image
    applied: bool

    def as_dict(self) -> dict[str, float | int | bool | None]:
        rms = None if np.isnan(self.rms_px) else self.rms_px  # no fit: JSON null, not NaN
        return {"row_offset_rms_px": rms, "row_offset_px": self.coef[0], "row_offset_matches": self.n_matches,
                "row_offset_applied": self.applied}


def measure_row_offset(rect_left: np.ndarray, rect_right: np.ndarray, min_rms_px: float, scale: float = 0.5) -> RowOffset:
    """The residual vertical offset of a rectified pair ((H, W[, 3]) each, full resolution).

    ``applied`` is set when the field is trusted (>= MIN_MATCHES matches) and its RMS reaches
    ``min_rms_px``: below half a pixel, the blur of resampling costs about as much as the offset.
    """
    h, w = rect_left.shape[:2]
    r = pair_residual("", rect_left, rect_right, scale=scale)
    if r.n_matches < MIN_MATCHES:
        return RowOffset((0.0, 0.0, 0.0), r.n_matches, float("nan"), False)
    coef = fit_dy_field(r.points, r.dy, (w, h))
    rms = r.systematic_dy_px  # the same fitted field's RMS over the image (what rectify reports)
    return RowOffset(tuple(float(c) for c in coef), r.n_matches, rms, rms >= min_rms_px)


def align_right_rows(rect_right: np.ndarray, offset: RowOffset) -> np.ndarray:
    """(H, W[, C]) right view with row y taken from y - dy(x, y): its matches move onto the left rows.

    The field is fitted at left-view positions; a right pixel sits d px to the left of its match,
    which changes the field by b·d/W, far below a pixel for the rig's roll. Borders replicate.
    """
    if not offset.applied:
        return rect_right
    h, w = rect_right.shape[:2]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    map_y = (ys - dy_field(np.asarray(offset.coef), xs, ys, (w, h))).astype(np.float32)
    return cv2.remap(rect_right, xs, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
