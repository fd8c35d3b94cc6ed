"""Calibration from lists of image paths: corners -> stereo -> full-resolution rectification.

This is the library entry point (the OpenCV sample images, benchmarks and tests call it on
plain files); :mod:`dcdp_capture.calib.session_stage` is the thin session layer over it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from ..config import BoardConfig, CalibrationConfig
from .corners import ViewCorners, board_points, detect_views, id_from_path
from .rectify import Rectification, rectify, rectify_maps, scale_intrinsics
from .stereo import STD_NAMES, CalibrationError, StereoResult, calibrate_views


@dataclass
class Calibration:
    """A finished calibration: the corners, the stereo solve, and the full-resolution model."""

    views: list[ViewCorners]
    stereo: StereoResult
    scale: float
    full_size: tuple[int, int]  # (w, h)
    K_left: np.ndarray  # full resolution
    K_right: np.ndarray
    rect: Rectification

    @property
    def D_left(self) -> np.ndarray:
        return self.stereo.left.D

    @property
    def D_right(self) -> np.ndarray:
        return self.stereo.right.D

    @property
    def baseline_mm(self) -> float:
        return float(np.linalg.norm(self.stereo.T))

    def maps(self, fixed_point: bool = True) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Full-resolution remap maps (left, right), each (map1, map2)."""
        r = self.rect
        return (
            rectify_maps(self.K_left, self.D_left, r.R1, r.P1, r.size, fixed_point=fixed_point),
            rectify_maps(self.K_right, self.D_right, r.R2, r.P2, r.size, fixed_point=fixed_point),
        )


def calibrate_images(
    left_paths: Sequence[str | os.PathLike],
    right_paths: Sequence[str | os.PathLike],
    board: BoardConfig,
    settings: CalibrationConfig | None = None,
    *,
    view_ids: Sequence[str] | None = None,
    progress: Callable[[str], None] | None = None,
) -> Calibration:
    """Calibrate a stereo pair from matching lists of checkerboard images (left[i] with right[i])."""
    settings = settings or CalibrationConfig()
    if len(left_paths) != len(right_paths):
        raise CalibrationError(f"{len(left_paths)} left images but {len(right_paths)} right images; they must pair up.")
    ids = list(view_ids) if view_ids is not None else [id_from_path(p) for p in left_paths]
    if len(set(ids)) != len(ids):
        ids = [f"{i:04d}" for i in range(1, len(left_paths) + 1)]
    s = settings.scale
    views = detect_views(ids, left_paths, right_paths, board, s, workers=settings.workers, progress=progress)
    stereo = calibrate_views(
        views, board_points(board), outlier_factor=settings.outlier_factor,
        outlier_min_px=settings.outlier_min_px, min_views=settings.min_views,
        refine_intrinsics=settings.refine_intrinsics, fix_k3=settings.fix_k3, progress=progress,
    )
    used = next(v for v in views if v.view_id == stereo.views_used[0])
    full_sizes = {sc.full_size for v in views if v.ok for sc in (v.left, v.right)}
    if len(full_sizes) > 1:
        raise CalibrationError(f"calibration images differ in full resolution ({sorted(full_sizes)}); all must match.")
    full = used.left.full_size
    K1, K2 = scale_intrinsics(stereo.left.K, s), scale_intrinsics(stereo.right.K, s)
    rect = rectify(K1, stereo.left.D, K2, stereo.right.D, full, stereo.R, stereo.T, alpha=settings.alpha)
    if progress:
        progress(
            f"calibrate: stereo RMS {stereo.rms_calib_px:.3f} px at scale {s:g}, "
            f"baseline {np.linalg.norm(stereo.T):.3f} mm, {len(stereo.views_used)} views used, "
            f"{len(stereo.views_rejected)} rejected"
        )
        if stereo.swapped:
            progress("calibrate: WARNING: left and right look swapped (the right camera is to the left of the left one).")
    return Calibration(views, stereo, s, full, K1, K2, rect)


def _std_full(std: dict[str, float], s: float) -> dict[str, float]:
    """Standard deviations of K entries to full resolution (distortion stds do not scale)."""
    return {k: (v / s if k in ("fx", "fy", "cx", "cy") else v) for k, v in std.items()}


def calibration_dict(cal: Calibration, *, nominal_baseline_mm: float | None = None, provenance: dict | None = None) -> dict[str, Any]:
    """The calibration.json document (docs/design.md keys, plus stds, nominal comparison, swap flag)."""
    st, s = cal.stereo, cal.scale
    doc: dict[str, Any] = {
        "image_size": list(cal.full_size),
        "calib_scale": s,
        "calib_size": list(st.calib_size),
        "rms_calib_px": st.rms_calib_px,
        "rms_px": st.rms_calib_px / s,
        "per_view_rms_calib_px": st.per_view_rms_calib_px,
        "epipolar_error_px": st.epipolar_error_calib_px / s,
        "views_used": st.views_used,
        "views_rejected": st.views_rejected,
        "detectors": {v.view_id: [v.left.detector, v.right.detector] for v in cal.views if v.ok},
        "K_left": cal.K_left,
        "D_left": cal.D_left,
        "K_right": cal.K_right,
        "D_right": cal.D_right,
        "R": st.R,
        "T": st.T,
        "baseline_mm": cal.baseline_mm,
        "baseline_std_mm": st.baseline_std_mm,
        "T_std_mm": st.T_std_mm,
        "R_std_deg": st.R_std_deg,
        "baseline_view_spread_mm": st.baseline_view_spread_mm,
        "std_left": _std_full(st.left.std, s),
        "std_right": _std_full(st.right.std, s),
        "std_names": list(STD_NAMES),
        "mono_rms_calib_px": {"left": st.left.rms_calib_px, "right": st.right.rms_calib_px},
        "swapped": st.swapped,
        "R1": cal.rect.R1,
        "R2": cal.rect.R2,
        "P1": cal.rect.P1,
        "P2": cal.rect.P2,
        "Q": cal.rect.Q,
        "f_rect_px": cal.rect.f_rect_px,
        "rectified_size": list(cal.rect.size),
        "roi_left": list(cal.rect.roi_left),
        "roi_right": list(cal.rect.roi_right),
    }
    if nominal_baseline_mm:
        doc["nominal_baseline_mm"] = nominal_baseline_mm
        doc["baseline_error_pct"] = 100.0 * (cal.baseline_mm - nominal_baseline_mm) / nominal_baseline_mm
    doc["provenance"] = provenance or {}
    return doc
