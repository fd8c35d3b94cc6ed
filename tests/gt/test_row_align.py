"""Row alignment before stereo: the residual vertical offset is measured and taken out of the right view."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dcdp_capture.gt.row_align import align_right_rows, measure_row_offset


def _moved(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """Content moved by (dx, dy) px (sub-pixel), borders replicated."""
    M = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@pytest.fixture(scope="module")
def real_left() -> np.ndarray:
    from skimage.data import stereo_motorcycle

    return stereo_motorcycle()[0]  # a real photograph (741x500)


@pytest.mark.parametrize("down_px", [1.5, -2.0])
def test_a_vertical_offset_is_measured_and_removed(real_left, down_px):
    right = _moved(real_left, -6.0, down_px)  # 6 px of disparity, rows off by down_px
    offset = measure_row_offset(real_left, right, min_rms_px=0.5, scale=1.0)
    assert offset.applied and offset.n_matches >= 100
    assert offset.coef[0] == pytest.approx(-down_px, abs=0.1)  # dy = y_left - y_right
    assert offset.rms_px == pytest.approx(abs(down_px), abs=0.1)
    aligned = align_right_rows(right, offset)
    again = measure_row_offset(real_left, aligned, min_rms_px=0.5, scale=1.0)
    assert abs(again.coef[0]) < 0.1 and not again.applied
    expect = _moved(real_left, -6.0, 0.0)
    inner = (slice(20, -20), slice(20, -20))
    assert np.abs(aligned[inner].astype(float) - expect[inner]).mean() < 3.0  # grey levels, resampling blur only


def test_a_roll_is_a_slope_along_x(real_left):
    h, w = real_left.shape[:2]
    slope = 3.0 / w  # the right view's rows tilt by 3 px across the image
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    right = cv2.remap(real_left, xs + 6.0, ys - slope * (xs - w / 2), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    offset = measure_row_offset(real_left, right, min_rms_px=0.5, scale=1.0)
    assert offset.applied and offset.coef[1] == pytest.approx(-3.0, abs=0.2)  # b: per image width
    again = measure_row_offset(real_left, align_right_rows(right, offset), min_rms_px=0.5, scale=1.0)
    assert again.rms_px < 0.15


def test_small_or_unmeasurable_offsets_are_left_alone(real_left):
    right = _moved(real_left, -6.0, 0.2)
    small = measure_row_offset(real_left, right, min_rms_px=0.5, scale=1.0)
    assert not small.applied and small.rms_px == pytest.approx(0.2, abs=0.1)
    assert align_right_rows(right, small) is right  # untouched, not resampled
    flat = np.full_like(real_left, 128)
    none = measure_row_offset(flat, flat, min_rms_px=0.5)
    assert not none.applied and none.as_dict()["row_offset_rms_px"] is None
