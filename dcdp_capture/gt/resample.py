"""From the full-resolution original left plane onto the cropped DP grid.

The DP views define the output grid: scale s_dp = W_dp / W_rgb (docs/design.md). Resizing the whole
full-resolution image to the DP size with INTER_AREA follows the pixel-centre rule exactly, and
cropping ``round(crop_px · s_dp)`` DP pixels afterwards is the same as cropping crop_dp / s_dp
full-resolution pixels: RGB, DP and depth stay aligned whatever s_dp is.

Depth is resampled mask-aware: the output value is the mean over the VALID full-resolution
pixels under it, so invalid depth never blends in, and an output pixel is valid when those cover
at least ``min_coverage`` of it and do not straddle a depth edge (their spread is small), so
background never blends into foreground. Two edge rules:

* built depth (gt/pair.py): an absolute spread, in disparity px, of ``EDGE_STD_DISP_PX``: stereo
  noise and the error measure are both in disparity px, and a real depth edge is a jump of
  several px; with ``MIN_COVERAGE`` = 1/2 (the valid part is the majority of the output pixel);
* the truth yardstick (gt/truth_eval.py, the benchmark): the relative spread ``EDGE_REL_STD`` of
  inverse depth with full coverage, as when the benchmark was set up, so that its figures stay
  comparable across mask designs.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import SessionError

EDGE_REL_STD = 0.02  # truth yardstick: relative spread of inverse depth under one output pixel that marks an edge
EDGE_STD_DISP_PX = 0.5  # built depth: spread (std, disparity px) that marks an edge: half the 1 px step of sample_disparity
MIN_COVERAGE = 0.5  # built depth: share of an output pixel its valid full-resolution pixels must cover


@dataclass(frozen=True)
class DpGrid:
    """The output grid: DP size (w, h), scale against the RGB image, crop in DP pixels."""

    dp_size: tuple[int, int]
    scale: float
    crop_dp: int

    @property
    def out_size(self) -> tuple[int, int]:
        w, h = self.dp_size
        return w - 2 * self.crop_dp, h - 2 * self.crop_dp

    def crop(self, img: np.ndarray) -> np.ndarray:
        c = self.crop_dp
        return img[c : img.shape[0] - c, c : img.shape[1] - c] if c else img

    def intrinsics(self, K_full: np.ndarray) -> np.ndarray:
        """K of the output grid from the full-resolution K (scale by s_dp, then shift by the crop)."""
        K = np.array(K_full, np.float64)
        s = self.scale
        out = K.copy()
        out[0, 0], out[1, 1], out[0, 1] = K[0, 0] * s, K[1, 1] * s, K[0, 1] * s
        out[0, 2] = (K[0, 2] + 0.5) * s - 0.5 - self.crop_dp
        out[1, 2] = (K[1, 2] + 0.5) * s - 0.5 - self.crop_dp
        return out


def dp_grid(rgb_size: tuple[int, int], dp_size: tuple[int, int], crop_px: int, what: str = "DP views") -> DpGrid:
    """Check that the DP views cover the RGB field of view on a uniformly scaled grid."""
    (w, h), (wd, hd) = rgb_size, dp_size
    sx, sy = wd / w, hd / h
    if abs(sx * h - hd) > 1.0 or abs(sy * w - wd) > 1.0:
        raise SessionError(
            f"{what} are {wd}x{hd}, not a uniform scale of the {w}x{h} RGB image; DP views must cover the same field of view."
        )
    crop_dp = int(round(crop_px * sx))
    if 2 * crop_dp >= min(wd, hd):
        raise SessionError(f"[gt] crop_px = {crop_px} leaves nothing of the {wd}x{hd} DP grid.")
    return DpGrid((wd, hd), sx, crop_dp)


def resample_image(img: np.ndarray, grid: DpGrid) -> np.ndarray:
    """An RGB (or any) full-resolution image onto the cropped DP grid (area average)."""
    return grid.crop(cv2.resize(img, grid.dp_size, interpolation=cv2.INTER_AREA))


def resample_masked(
    values: np.ndarray,
    valid: np.ndarray,
    grid: DpGrid,
    *,
    max_std: float | None = None,
    max_rel_std: float | None = EDGE_REL_STD,
    min_coverage: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) float values with a validity mask -> cropped DP grid, without blending invalid in.

    An output pixel is valid where its valid full-resolution pixels cover >= ``min_coverage`` of
    it and their standard deviation is <= ``max_std`` (in the values' units) and <= ``max_rel_std``
    times their mean (either rule off with None). Returns float32 values (0 where invalid) and the
    output mask.
    """
    v = np.where(valid, values, 0.0).astype(np.float32)
    m = valid.astype(np.float32)
    size = grid.dp_size
    area = lambda a: cv2.resize(a, size, interpolation=cv2.INTER_AREA)  # noqa: E731
    num, den, sq = area(v), area(m), area(v * v)
    covered = den >= min(min_coverage, 1.0) - 1e-3  # float32 area sums of 1.0 land a little below 1
    covered &= den > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(covered, num / np.maximum(den, 1e-6), 0.0)
        std = np.sqrt(np.maximum(sq / np.maximum(den, 1e-6) - mean * mean, 0.0))
    ok = covered
    if max_std is not None:
        ok &= std <= max_std
    if max_rel_std is not None:
        ok &= std <= max_rel_std * np.abs(mean)
    return grid.crop(np.where(ok, mean, 0.0).astype(np.float32)), grid.crop(ok)
