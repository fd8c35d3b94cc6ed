"""Stereo on one rectified pair by build-gt's rules (gt/rectified.py), on arrays alone."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dcdp_capture.config import GtConfig
from dcdp_capture.errors import DcdpError
from dcdp_capture.gt.rectified import (
    DETAIL_FACTORS,
    TRAINING_FINE_SHARE,
    detail_factor,
    fine_octave_share,
    is_learned,
    rectified_stereo,
    stereo_inputs,
    stereo_scale,
    to_stereo_scale,
)


class ConstantBackend:
    """Answers disparity ``d_px`` (in px of what it is given) everywhere, confidence 1; records its inputs."""

    name = identity = "constant"
    lr_sigma_px = 1.0

    def __init__(self, d_px: float):
        self.d_px, self.seen = d_px, []

    def disparity(self, left, right, max_disp=256):
        self.seen.append((left.shape, right.copy(), max_disp))
        return np.full(left.shape[:2], self.d_px, np.float32), np.ones(left.shape[:2], np.float32)


def _texture(h: int, w: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 1.5)
    return np.repeat(np.clip(noise * 2 - 128, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


@pytest.mark.parametrize("scale", [0.5, 1.0, 2.0])
def test_disparity_comes_back_in_full_resolution_px(scale):
    left = _texture(96, 128)
    backend = ConstantBackend(3.0)
    gt = GtConfig(row_align=False, stereo_scale=scale, stereo_max_mpx=0.0)
    out = rectified_stereo(left, left.copy(), backend, gt, max_disp_px=40)
    (shape, _, max_disp), = backend.seen
    assert shape[:2] == (round(96 * scale), round(128 * scale)) and out.scale == scale
    assert max_disp % 16 == 0 and max_disp >= 40 * scale  # the search at the stereo scale covers 40 full-res px
    assert out.disparity.shape == (96, 128) and np.allclose(out.disparity, 3.0 / scale)
    assert out.trusted.all() and out.trusted_fraction == 1.0 and out.row_offset is None


def test_the_scale_is_raised_up_to_stereo_max_scale_within_the_pixel_budget():
    gt = GtConfig(stereo_max_scale=2.0)  # stereo_max_mpx 3: a 0.37 MP pair may double
    assert stereo_scale(gt, (741, 500)) == 2.0
    assert stereo_scale(gt, (2000, 1500)) == 1.0 and stereo_scale(gt, (4000, 3000)) == 0.5
    assert stereo_scale(GtConfig(), (741, 500)) == 1.0  # the default: never enlarged


def test_the_fine_octave_share_measures_detail_per_pixel_not_contrast():
    rng = np.random.default_rng(0)
    noise = rng.uniform(0, 255, (96, 128)).astype(np.float32)
    assert fine_octave_share(np.full((32, 32), 7.0, np.float32)) == 0.0  # no gradient at all
    blurred = [fine_octave_share(cv2.GaussianBlur(noise, (0, 0), s)) for s in (1.0, 2.0)]
    assert fine_octave_share(noise) > 0.9 > blurred[0] > blurred[1]  # pixel noise, then ever softer
    assert fine_octave_share(0.25 * noise + 40) == pytest.approx(fine_octave_share(noise), abs=1e-5)
    enlarged = cv2.resize(noise, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
    assert fine_octave_share(enlarged) < fine_octave_share(noise)  # enlarging moves detail to coarser octaves


def test_the_detail_factor_enlarges_sharp_views_only():
    from skimage.data import stereo_motorcycle

    sharp = stereo_motorcycle()[0]  # a real photo, sharper per pixel than the training renders
    assert fine_octave_share(sharp) > TRAINING_FINE_SHARE
    assert detail_factor(sharp) == DETAIL_FACTORS[-1]
    soft = cv2.GaussianBlur(sharp, (0, 0), 1.5)
    assert fine_octave_share(soft) < TRAINING_FINE_SHARE and detail_factor(soft) == 1.0
    gray = cv2.cvtColor(sharp, cv2.COLOR_RGB2GRAY)
    assert detail_factor(sharp, reference=fine_octave_share(to_stereo_scale(gray, 1.5))) == 1.5  # the smallest that reaches it


def test_match_detail_raises_the_scale_within_the_pixel_budget():
    from skimage.data import stereo_motorcycle

    left = stereo_motorcycle()[0]  # 741x500, 0.37 MP
    assert stereo_inputs(left, left, GtConfig(row_align=False, match_detail=False), max_disp_px=32).scale == 1.0
    on = GtConfig(row_align=False)  # the default since 2026-12-23
    assert on.match_detail
    raised = stereo_inputs(left, left, on, max_disp_px=32)
    assert raised.scale == 2.0 and raised.detail_raised  # build-gt's and dcdp disparity's "(detail)"
    budget = GtConfig(row_align=False, match_detail=True, stereo_max_mpx=0.37 * 2.25)  # room for 1.5x, not 2x
    assert stereo_inputs(left, left, budget, max_disp_px=32).scale == pytest.approx(1.5, abs=0.01)
    soft = cv2.GaussianBlur(left, (0, 0), 1.5)
    kept = stereo_inputs(soft, soft, on, max_disp_px=32)
    assert kept.scale == 1.0 and not kept.detail_raised  # already softer than the training renders
    fixed = GtConfig(row_align=False, stereo_max_mpx=0.0)  # 0 MP: no raise of either kind
    assert stereo_inputs(left, left, fixed, max_disp_px=32).scale == fixed.stereo_scale
    assert stereo_inputs(left, left, on, max_disp_px=32, learned=False).scale == 1.0  # SGBM: not its training data
    from dcdp_capture.stereo.backends import SgbmBackend

    assert not is_learned(SgbmBackend()) and is_learned(ConstantBackend(1.0))


def test_rows_are_aligned_before_the_backend_sees_the_pair():
    from skimage.data import stereo_motorcycle

    left = stereo_motorcycle()[0]
    M = np.array([[1.0, 0.0, -6.0], [0.0, 1.0, 2.0]])  # 6 px disparity, right view 2 px lower
    right = cv2.warpAffine(left, M, (left.shape[1], left.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    backend = ConstantBackend(6.0)
    gt = GtConfig(match_detail=False)  # the constant backend's 6 px hold at 1x only
    inputs = stereo_inputs(left, right, gt, max_disp_px=32, row_align_scale=1.0)
    assert inputs.row_offset.applied and inputs.row_offset.coef[0] == pytest.approx(-2.0, abs=0.1)
    out = rectified_stereo(left, right, backend, gt, max_disp_px=32, row_align_scale=1.0)
    seen_right = backend.seen[0][1]
    unshifted = np.array([[1.0, 0.0, -6.0], [0.0, 1.0, 0.0]])
    expect = cv2.warpAffine(left, unshifted, (left.shape[1], left.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inner = (slice(20, -20), slice(20, -20))
    assert np.abs(seen_right[inner].astype(float) - expect[inner]).mean() < 3.0  # rows back in place
    assert out.row_offset.applied
    off = stereo_inputs(left, right, GtConfig(row_align=False, match_detail=False), max_disp_px=32)
    assert off.row_offset is None and np.array_equal(off.right, right)


def test_views_of_different_sizes_are_refused():
    with pytest.raises(DcdpError, match="differ in size"):
        stereo_inputs(_texture(32, 48), _texture(32, 40), GtConfig(), max_disp_px=16)
