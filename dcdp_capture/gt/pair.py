"""One scene pair's ground truth: rectify, stereo, confidence, back-project, crop, resample.

Data flow (DESIGN.md, "The pipeline"): the two RGB images are rectified with the session's maps;
a residual vertical offset of the pair is measured and taken out of the right view's columns
(gt/row_align.py, ``[gt] row_align``); the disparity backend runs at the stereo scale
(:func:`stereo_scale`); its disparity is upsampled to the full rectified grid; trusted pixels are
kept (left-right check, texture: gt/confidence.py); each pixel of the ORIGINAL left image looks up
its rectified disparity (exact or sign back-projection) and gets its depth along the original
optical axis; RGB and depth are brought onto the cropped DP grid (gt/resample.py). The DP views
themselves are never warped: only cropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from ..calib.rectify import remap
from ..config import GtConfig, SessionConfig
from ..errors import SessionError
from ..imageio import read_image, read_rgb8
from ..session import Session
from .backproject import depth_along_original_axis, original_to_rectified, sample_disparity
from .confidence import confident_mask
from .resample import EDGE_STD_DISP_PX, MIN_COVERAGE, dp_grid, resample_image, resample_masked
from .row_align import align_right_rows, measure_row_offset


@dataclass
class Geometry:
    """The session's calibration as arrays, plus the back-projection maps (computed once)."""

    calibration: dict[str, Any]
    maps: dict[str, np.ndarray]
    _backproject: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def matrix(self, key: str) -> np.ndarray:
        return np.asarray(self.calibration[key], np.float64)

    @property
    def image_size(self) -> tuple[int, int]:
        w, h = self.calibration["image_size"]
        return int(w), int(h)

    @property
    def baseline_mm(self) -> float:
        return float(self.calibration["baseline_mm"])

    @property
    def f_rect_px(self) -> float:
        return float(self.matrix("P1")[0, 0])

    def backproject_maps(self, method: str) -> tuple[np.ndarray, np.ndarray]:
        if method not in self._backproject:
            self._backproject[method] = original_to_rectified(
                self.image_size, self.matrix("K_left"), self.matrix("D_left"), self.matrix("R1"), self.matrix("P1"), method
            )
        return self._backproject[method]


def stereo_scale(gt: GtConfig, rect_size: tuple[int, int]) -> float:
    """Resolution factor of the stereo run for a (w, h) rectified image.

    ``[gt] stereo_scale``, raised toward 1 while the stereo image stays within ``stereo_max_mpx``
    megapixels: s = max(stereo_scale, min(1, sqrt(max_mpx / MP))); 0 MP switches the raise off.

    The budget's default, 3 MP, is what the default 0.5 gives a 12 MP phone image, so a 12 MP
    session runs at 0.5 and a smaller one at up to full resolution (a 1280x960 one at 1.0: its
    error in full-resolution px is then not doubled by the upsampling).
    """
    s = gt.stereo_scale
    if gt.stereo_max_mpx > 0:
        w, h = rect_size
        s = max(s, min(1.0, math.sqrt(gt.stereo_max_mpx * 1e6 / (w * h))))
    return s


def max_disparity_px(geometry: Geometry, min_depth_m: float, scale: float) -> int:
    """Search range at the stereo scale for the nearest expected depth, a multiple of 16."""
    full = geometry.f_rect_px * geometry.baseline_mm / 1000.0 / min_depth_m
    return max(16, int(math.ceil(full * scale / 16.0)) * 16)


def _upsample_disparity(disp_small: np.ndarray, size: tuple[int, int], scale: float) -> np.ndarray:
    """Back to full rectified resolution: positions by the pixel-centre rule, values / scale.

    Bilinear where the neighbourhood is smooth, nearest across depth edges (no halfway depths).
    """
    lin = cv2.resize(disp_small, size, interpolation=cv2.INTER_LINEAR)
    near = cv2.resize(disp_small, size, interpolation=cv2.INTER_NEAREST)
    k = np.ones((3, 3), np.uint8)
    spread = cv2.resize(cv2.dilate(disp_small, k) - cv2.erode(disp_small, k), size, interpolation=cv2.INTER_NEAREST)
    return (np.where(spread <= 1.0, lin, near) / scale).astype(np.float32)


def build_pair(session: Session, pair_id: str, geometry: Geometry, backend: Any, method: str) -> dict[str, Any]:
    """All arrays of one sample plus what the report needs; raises SessionError for a bad pair."""
    cfg: SessionConfig = session.config
    paths = {side: session.find_image("scenes", side, pair_id) for side in ("left", "right")}
    dp_paths = {side: session.dp_path(pair_id, side) for side in ("left", "right")}
    if None in paths.values():
        raise SessionError(f"scene pair {pair_id} lacks a side.")
    for side, p in dp_paths.items():
        if not p.exists():
            raise SessionError(f"scene pair {pair_id} has no DP {side} view ({session.rel(p)}).")
    left, right = read_rgb8(paths["left"]), read_rgb8(paths["right"])
    size = geometry.image_size
    for side, img in (("left", left), ("right", right)):
        if (img.shape[1], img.shape[0]) != size:
            raise SessionError(
                f"scene pair {pair_id}: the {side} image is {img.shape[1]}x{img.shape[0]}, the calibration is for {size[0]}x{size[1]}."
            )
    rect_l = remap(left, geometry.maps["left_map1"], geometry.maps["left_map2"])
    rect_r = remap(right, geometry.maps["right_map1"], geometry.maps["right_map2"])
    rect_size = (rect_l.shape[1], rect_l.shape[0])
    row_offset = None
    if cfg.gt.row_align:  # the rows a rig leaves misaligned, taken out before stereo (gt/row_align.py)
        row_offset = measure_row_offset(rect_l, rect_r, cfg.gt.row_align_min_px, scale=cfg.calibration.residual_scale)
        rect_r = align_right_rows(rect_r, row_offset)

    # stereo at the configured scale, then back to the full rectified grid
    s = stereo_scale(cfg.gt, rect_size)
    small = (max(16, round(rect_size[0] * s)), max(16, round(rect_size[1] * s)))
    if small != rect_size:
        rect_l_s = cv2.resize(rect_l, small, interpolation=cv2.INTER_AREA)
        rect_r_s = cv2.resize(rect_r, small, interpolation=cv2.INTER_AREA)
    else:
        rect_l_s, rect_r_s = rect_l, rect_r
    max_disp = max_disparity_px(geometry, cfg.gt.min_depth_m, s)
    disp_small, conf_backend = backend.disparity(rect_l_s, rect_r_s, max_disp)
    conf_small, trusted_small = confident_mask(
        conf_backend, rect_l_s, cfg.gt, scale=s, lr_sigma_px=getattr(backend, "lr_sigma_px", None)
    )
    disp_rect = _upsample_disparity(disp_small.astype(np.float32), rect_size, s)
    trusted = cv2.resize(trusted_small.astype(np.uint8), rect_size, interpolation=cv2.INTER_NEAREST) > 0
    conf_rect = cv2.resize(conf_small, rect_size, interpolation=cv2.INTER_NEAREST)

    # back to the original left plane
    map_x, map_y = geometry.backproject_maps(method)
    disp_o, valid = sample_disparity(disp_rect, trusted, map_x, map_y)
    depth_o = depth_along_original_axis(map_x, map_y, disp_o, valid, geometry.matrix("R1"), geometry.matrix("P1"), geometry.baseline_mm)
    valid &= depth_o > 0
    conf_o = cv2.remap(conf_rect, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
    user_mask = _user_mask(session, pair_id, size)
    if user_mask is not None:
        valid &= ~user_mask

    # onto the cropped DP grid
    dp_left, dp_right = read_image(dp_paths["left"]), read_image(dp_paths["right"])
    if dp_left.dtype != np.uint16 or dp_left.ndim != 2 or dp_left.shape != dp_right.shape:
        raise SessionError(f"scene pair {pair_id}: DP views must be two single-channel 16-bit images of one size.")
    grid = dp_grid(size, (dp_left.shape[1], dp_left.shape[0]), cfg.gt.crop_px, what=f"the DP views of pair {pair_id}")
    with np.errstate(divide="ignore"):
        inv_full = np.where(valid, 1.0 / np.maximum(depth_o, 1e-9), 0.0)
    # the edge rule in disparity px: f·B/Z spreads over an output pixel as its disparity does
    fb_px_m = geometry.f_rect_px * geometry.baseline_mm / 1000.0
    inv_depth, mask = resample_masked(
        inv_full, valid, grid, max_std=EDGE_STD_DISP_PX / fb_px_m, max_rel_std=None, min_coverage=MIN_COVERAGE
    )
    disparity, _ = resample_masked(disp_o, valid, grid, max_rel_std=None, min_coverage=MIN_COVERAGE)
    confidence, _ = resample_masked(conf_o, valid, grid, max_rel_std=None, min_coverage=MIN_COVERAGE)
    disparity, confidence = np.where(mask, disparity, 0.0), np.where(mask, confidence, 0.0)
    sample = {
        "rgb": resample_image(left, grid),
        "dp_left": grid.crop(dp_left),
        "dp_right": grid.crop(dp_right),
        "disparity": disparity,
        "inv_depth": inv_depth,
        "mask": mask.astype(np.uint8),
        "confidence": np.clip(confidence, 0, 1).astype(np.float16),
    }
    return {
        "sample": sample,
        "K_out": grid.intrinsics(geometry.matrix("K_left")),
        "crop_dp": grid.crop_dp,
        "disp_small": disp_small.astype(np.float32),
        "conf_small": conf_small,
        "max_disp_small_px": max_disp,
        "stereo_scale": s,
        "valid_fraction": float(mask.mean()),
        "trusted_fraction_rect": float(trusted.mean()),
        "row_offset": row_offset.as_dict() if row_offset else None,
    }


def _user_mask(session: Session, pair_id: str, size: tuple[int, int]) -> np.ndarray | None:
    """masks/NNNN.png (non-zero = exclude) at the left image's size; other sizes resized, nearest."""
    path = session.mask_path(pair_id)
    if not path.exists():
        return None
    m = read_image(path)
    if m.ndim == 3:
        m = m.max(axis=2)
    if (m.shape[1], m.shape[0]) != size:
        m = cv2.resize(m, size, interpolation=cv2.INTER_NEAREST)
    return m > 0
