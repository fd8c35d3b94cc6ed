"""The trust rule (left-right check in full-resolution px, texture where it is marginal), the
stereo-scale rule and the mask-aware resampling onto the DP grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dcdp_capture.config import GtConfig
from dcdp_capture.gt.confidence import confident_mask, lr_disagreement_px
from dcdp_capture.gt.rectified import stereo_scale
from dcdp_capture.gt.resample import EDGE_STD_DISP_PX, dp_grid, resample_masked


def _textured_and_flat(h: int = 32, w: int = 64) -> np.ndarray:
    """Grey image: random texture (std ~ 40 grey levels) on the left half, flat on the right half."""
    rng = np.random.default_rng(0)
    img = np.full((h, w), 128, np.uint8)
    img[:, : w // 2] = rng.integers(60, 200, (h, w // 2))
    return img


def _confidence_for(delta_full_px: np.ndarray, scale: float) -> np.ndarray:
    """The network's confidence exp(-|Δ| / 1 px) for a disagreement given in full-resolution px."""
    return np.exp(-delta_full_px * scale).astype(np.float32)


def test_lr_disagreement_is_in_full_resolution_px():
    conf = np.array([1.0, math.exp(-0.5), 0.0], np.float32)
    np.testing.assert_allclose(lr_disagreement_px(conf, 1.0, 0.5)[:2], [0.0, 1.0], atol=1e-6)
    assert np.isinf(lr_disagreement_px(conf, 1.0, 0.5)[2])  # no match in the right view at all


@pytest.mark.parametrize("scale", [0.5, 1.0])
def test_texture_matters_only_where_the_left_right_check_is_marginal(scale):
    gt = GtConfig(max_lr_px=0.75, max_lr_px_textured=2.0, min_texture=2.0)  # the rule, not the defaults
    img = _textured_and_flat()
    h, w = img.shape
    cols = {"strong": 4, "marginal": 12, "bad": 20}  # columns inside the textured half; + w // 2 in the flat half
    delta = np.zeros((h, w), np.float32)
    for name, value in (("strong", 0.5), ("marginal", 1.5), ("bad", 2.5)):
        delta[:, cols[name]] = value
        delta[:, cols[name] + w // 2] = value
    _, trusted = confident_mask(_confidence_for(delta, scale), img, gt, scale=scale, lr_sigma_px=1.0)
    row = trusted[h // 2]
    assert row[cols["strong"]] and row[cols["strong"] + w // 2]  # a clear left-right agreement: trusted anywhere
    assert row[cols["marginal"]] and not row[cols["marginal"] + w // 2]  # marginal: only where textured
    assert not row[cols["bad"]] and not row[cols["bad"] + w // 2]


def test_a_backend_without_px_disagreement_keeps_the_plain_rule():
    gt = GtConfig()
    img = _textured_and_flat()
    conf = np.ones(img.shape, np.float32)
    conf[:, 10] = 0.4  # below min_confidence
    _, trusted = confident_mask(conf, img, gt, scale=1.0, lr_sigma_px=None)
    w = img.shape[1]
    assert trusted[:, 5].all() and not trusted[:, 10].any() and not trusted[:, w - 5].any()  # flat: untrusted


@pytest.mark.parametrize(
    ("size", "overrides", "expected"),
    [
        ((4000, 3000), {}, 0.5),  # a 12 MP phone image: the default
        ((4032, 3024), {}, 0.5),  # slightly over 12 MP: never below stereo_scale
        ((1280, 960), {}, 1.0),  # 1.2 MP: full resolution fits the 3 MP budget
        ((2828, 2121), {}, pytest.approx(math.sqrt(3e6 / (2828 * 2121)))),  # 6 MP: in between
        ((1280, 960), {"stereo_max_mpx": 0.0}, 0.5),  # the rule switched off
        ((4000, 3000), {"stereo_scale": 0.75}, 0.75),
    ],
)
def test_stereo_scale_rule(size, overrides, expected):
    assert stereo_scale(GtConfig(**overrides), size) == expected


def _grid_2x():
    return dp_grid((8, 4), (4, 2), 0)  # every output pixel covers 2x2 full-resolution pixels


def test_resampling_keeps_a_partly_covered_pixel_of_one_surface_and_drops_an_edge():
    values = np.full((4, 8), 0.5, np.float32)  # inverse depth 1/m
    valid = np.ones((4, 8), bool)
    valid[0:2, 0:2] = [[True, False], [False, True]]  # output (0, 0): half covered, one surface
    valid[0:2, 2:4] = [[True, False], [False, False]]  # output (0, 1): a quarter: not enough
    values[0:2, 5] = 0.9  # output (0, 2): straddles a depth edge (0.5 | 0.9 1/m)
    fb = 25.0  # px * m: 0.4 1/m is a 10 px disparity jump
    out, ok = resample_masked(values, valid, _grid_2x(), max_std=EDGE_STD_DISP_PX / fb, max_rel_std=None, min_coverage=0.5)
    assert ok[0, 0] and out[0, 0] == pytest.approx(0.5)
    assert not ok[0, 1] and not ok[0, 2] and ok[0, 3] and ok[1].all()
    # the truth yardstick's rule (the default): full coverage only
    _, ok_default = resample_masked(values, valid, _grid_2x())
    assert not ok_default[0, 0] and not ok_default[0, 2] and ok_default[1].all()


def test_the_edge_rule_is_absolute_in_disparity_px():
    """Stereo noise of 0.2 px on a far surface (disparity 3 px) is no edge; the relative 2 % rule called it one."""
    fb = 25.0
    disp = np.full((4, 8), 3.0, np.float32)
    disp[::2, ::2] += 0.2
    disp[1::2, 1::2] -= 0.2
    values = disp / fb
    valid = np.ones_like(disp, bool)
    _, ok_abs = resample_masked(values, valid, _grid_2x(), max_std=EDGE_STD_DISP_PX / fb, max_rel_std=None)
    _, ok_rel = resample_masked(values, valid, _grid_2x())
    assert ok_abs.all() and not ok_rel.any()
