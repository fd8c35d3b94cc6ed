"""SGBM and the network fused (stereo/fused.py): the per-pixel rule and its disagreement."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.stereo.backends import get_backend
from dcdp_capture.stereo.fused import FusedBackend, census_costs, despeckle, fuse, sgbm_wins


def test_the_rule_takes_from_each_method_what_it_is_trusted_for():
    d_net = np.array([[10.0, 10.0, 10.0, 10.0, 10.0]], np.float32)
    c_net = np.array([[1.0, 1.0, np.exp(-0.25), 1.0, np.exp(-0.5)]], np.float32)  # own disagreements 0, 0, 0.25, 0, 0.5 px
    d_sgbm = np.array([[11.0, 20.0, 20.0, 0.0, 0.0]], np.float32)
    answered = np.array([[True, True, True, False, False]])
    sgbm_wins = np.array([[False, True, False, True, True]])  # where it matters: the 2nd and 3rd pixels disagree
    disp, conf = fuse(d_net, c_net, d_sgbm, answered, sgbm_wins, agree_px=2.0, sigma_px=1.0)
    # agree: the mean; disagree: the better match; no SGBM answer: the network
    assert disp.tolist() == [[10.5, 20.0, 10.0, 10.0, 10.0]]
    delta = -np.log(conf)
    # |d_sgbm - d_net| where they agree or SGBM won; the network's own disagreement where it won or SGBM had none
    assert delta[0] == pytest.approx([1.0, 10.0, 0.25, 0.0, 0.5], abs=1e-6)


def test_an_unanswered_pixel_the_network_cannot_check_is_not_trusted():
    one = np.ones((1, 1), np.float32)
    disp, conf = fuse(one, 0 * one, 0 * one, np.zeros((1, 1), bool), np.ones((1, 1), bool), 2.0, 1.0)
    assert conf[0, 0] == 0.0 and np.isfinite(disp).all()


def test_the_census_cost_counts_the_neighbours_whose_order_differs():
    left = np.zeros((7, 7), np.float32)
    left[3, 3] = 10.0  # a bright centre: all 48 neighbours darker
    same = census_costs(left, left, np.zeros((7, 7), np.float32), window_px=1)[0]
    assert same[3, 3] == 0.0
    dark = left.copy()
    dark[3, 3] = -10.0  # the centre darker than all of them: every one of the 48 comparisons flips
    assert census_costs(left, dark, np.zeros((7, 7), np.float32), window_px=1)[0][3, 3] == 48.0
    with pytest.raises(ValueError, match="radius"):
        census_costs(left, left, np.zeros((7, 7), np.float32), radius=8)


def test_the_census_cost_prefers_the_true_disparity():
    from dcdp_capture.stereo.synth import render_pair

    p = render_pair(3, "planes", (160, 120), supersample=1)
    wrong = p.disp + 6.0
    true_cost, wrong_cost = census_costs(p.left, p.right, p.disp, wrong)
    assert true_cost.shape == (120, 160) and true_cost.dtype == np.float32
    inside = p.nonocc & (np.arange(160)[None, :] > 40)  # both candidates land inside the right view
    assert (true_cost < wrong_cost)[inside].mean() > 0.9


def test_the_fused_backend_runs_both_and_names_both():
    from dcdp_capture.stereo.synth import render_pair

    b = get_backend("fused", flip_check=False)
    assert isinstance(b, FusedBackend) and b.lr_sigma_px == 1.0
    assert b.identity.startswith("fused:agree2:flat2:median3:census3w9:sgbm-r") and b.network.identity in b.identity
    p = render_pair(1, "planes", (128, 96), supersample=1, texel_size=64)
    disp, conf = b.disparity(p.left, p.right, 48)
    assert disp.shape == conf.shape == (96, 128) and np.isfinite(disp).all() and 0 <= conf.min() <= conf.max() <= 1
    err = np.abs(disp - p.disp)[p.nonocc]
    assert np.median(err) < 1.0


def test_sgbm_wins_only_where_the_view_is_textured():
    from dcdp_capture.stereo.synth import render_pair

    p = render_pair(3, "planes", (160, 120), supersample=1)
    left, right = p.left.copy(), p.right.copy()
    left[:, :80] = 128  # the left half flat: no evidence for either disparity there
    wins = sgbm_wins(left, right, p.disp, p.disp + 6.0, min_texture=2.0)
    inside = p.nonocc & (np.arange(160)[None, :] > 40)
    assert wins[:, :77].sum() == 0  # 7x7 texture: the 3 columns next to the textured half see some
    assert wins[:, 84:][inside[:, 84:]].mean() > 0.9
    assert sgbm_wins(left, right, p.disp, p.disp + 6.0, min_texture=0.0)[:, 84:][inside[:, 84:]].mean() > 0.9


def test_a_backend_built_for_gt_takes_its_min_texture():
    from dcdp_capture.config import GtConfig
    from dcdp_capture.gt.rectified import gt_backend

    b = gt_backend(GtConfig(min_texture=5.0), "fused")
    assert b.min_texture == 5.0 and ":flat5:" in b.identity
    assert get_backend("fused").min_texture == GtConfig().min_texture


def test_despeckle_removes_isolated_values_and_keeps_edges():
    disp = np.full((9, 12), 10.0, np.float32)
    disp[:, 6:] = 30.0  # a depth edge
    disp[4, 2] = 12.0  # an isolated SGBM value inside the near plane
    out = despeckle(disp)
    assert out[4, 2] == 10.0
    assert (out[:, :6] == 10.0).all() and (out[:, 6:] == 30.0).all()
