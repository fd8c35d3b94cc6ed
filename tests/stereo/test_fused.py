"""SGBM and the network fused (stereo/fused.py): the per-pixel rule and its disagreement."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.stereo.backends import get_backend
from dcdp_capture.stereo.fused import FusedBackend, fuse


def test_the_rule_takes_from_each_method_what_it_is_trusted_for():
    d_net = np.array([[10.0, 10.0, 10.0, 10.0]], np.float32)
    c_net = np.array([[1.0, 1.0, 1.0, np.exp(-0.5)]], np.float32)  # the last: the network's own 0.5 px disagreement
    d_sgbm = np.array([[11.0, 20.0, 0.0, 0.0]], np.float32)
    answered = np.array([[True, True, False, False]])
    disp, conf = fuse(d_net, c_net, d_sgbm, answered, agree_px=2.0, sigma_px=1.0)
    assert disp.tolist() == [[10.5, 20.0, 10.0, 10.0]]  # agree: mean; disagree: SGBM; no SGBM answer: the network
    delta = -np.log(conf)
    assert delta[0] == pytest.approx([1.0, 10.0, 0.0, 0.5], abs=1e-6)  # |d_sgbm - d_net| where SGBM answered


def test_an_unanswered_pixel_the_network_cannot_check_is_not_trusted():
    disp, conf = fuse(np.ones((1, 1), np.float32), np.zeros((1, 1), np.float32), np.zeros((1, 1), np.float32),
                      np.zeros((1, 1), bool), 2.0, 1.0)
    assert conf[0, 0] == 0.0 and np.isfinite(disp).all()


def test_the_fused_backend_runs_both_and_names_both():
    from dcdp_capture.stereo.synth import render_pair

    b = get_backend("fused", flip_check=False)
    assert isinstance(b, FusedBackend) and b.lr_sigma_px == 1.0
    assert b.identity.startswith("fused:agree2:sgbm-r") and b.network.identity in b.identity
    p = render_pair(1, "planes", (128, 96), supersample=1, texel_size=64)
    disp, conf = b.disparity(p.left, p.right, 48)
    assert disp.shape == conf.shape == (96, 128) and np.isfinite(disp).all() and 0 <= conf.min() <= conf.max() <= 1
    err = np.abs(disp - p.disp)[p.nonocc]
    assert np.median(err) < 1.0
