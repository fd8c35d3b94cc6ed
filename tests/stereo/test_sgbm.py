"""The classical backend: OpenCV SGBM + WLS, dense output, hole filling, the backend factory."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.errors import DcdpError
from dcdp_capture.stereo.backends import get_backend
from dcdp_capture.stereo.sgbm import fill_holes_background, sgbm_disparity


def _textured_pair(shift: int, h: int = 80, w: int = 120):
    import cv2

    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + shift)).astype(np.float32), (0, 0), 1.2)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    left = np.repeat(tex[:, :w, None], 3, axis=2)
    right = np.repeat(tex[:, shift:, None], 3, axis=2)  # right(x - shift) = left(x): x_right = x_left - d
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


@pytest.mark.parametrize("wls", [True, False])
def test_sgbm_recovers_a_constant_shift(wls):
    left, right = _textured_pair(7)
    disp, conf = sgbm_disparity(left, right, 32, wls=wls)
    assert disp.shape == (80, 120) and disp.dtype == np.float32 and np.isfinite(disp).all()
    assert conf.min() >= 0 and conf.max() <= 1
    assert np.median(np.abs(disp[10:-10, 40:-10] - 7)) < 0.5


def test_fill_takes_the_farther_neighbour():
    d = np.array([[5.0, 0, 0, 2.0], [0, 0, 0, 0], [0, 3.0, 0, 0]], np.float32)
    valid = d > 0
    out = fill_holes_background(d, valid)
    np.testing.assert_array_equal(out[0], [5, 2, 2, 2])
    np.testing.assert_array_equal(out[2], [3, 3, 3, 3])
    assert np.isfinite(out).all() and out[1].tolist() in ([5, 2, 2, 2], [3, 3, 3, 3])


def test_backend_factory():
    left, right = _textured_pair(5)
    disp, conf = get_backend("sgbm").disparity(left, right, 32)
    assert disp.shape == left.shape[:2]
    assert get_backend("shipped").model.cfg.name == "dcdp-stereo-s2"  # the bundled weights
    with pytest.raises(DcdpError, match="differ in size"):
        get_backend("sgbm").disparity(left, right[:, :-1], 32)


def test_without_bundled_weights_shipped_fails_in_one_sentence(monkeypatch):
    from dcdp_capture.stereo import backends

    monkeypatch.setattr(backends, "shipped_weights", lambda: None)  # an installation without the weights file
    with pytest.raises(DcdpError, match="no trained stereo weights are bundled"):
        get_backend("shipped")


def test_shipped_weights_are_trained():
    """The bundled network beats SGBM+WLS on held-out procedural scenes (boxes: never trained on).

    A regression check that the file is the trained network (tools/bench_stereo.py measures it
    properly); non-occluded EPE on two held-out scenes at 320x240.
    """
    from dcdp_capture.stereo.synth import render_pair

    net, sgbm = get_backend("shipped"), get_backend("sgbm")
    epe = {"net": [], "sgbm": []}
    for seed in (1_000_000, 1_000_001):  # the benchmark's held-out seed range
        p = render_pair(seed, "boxes", (320, 240))
        for name, backend in (("net", net), ("sgbm", sgbm)):
            d, conf = backend.disparity(p.left, p.right, 96)
            assert d.shape == p.disp.shape and np.isfinite(d).all() and conf.min() >= 0 and conf.max() <= 1
            epe[name].append(float(np.abs(d - p.disp)[p.nonocc].mean()))
    assert np.mean(epe["net"]) < np.mean(epe["sgbm"]), epe


@pytest.mark.parametrize("wls", [True, False])
def test_sgbm_answers_in_the_left_band(wls):
    """x < max_disp: OpenCV alone leaves it empty; with the left padding the true match is found there."""
    left, right = _textured_pair(7)
    disp, conf = sgbm_disparity(left, right, 32, wls=wls)
    band = np.abs(disp[10:-10, 10:32] - 7)  # x in [10, 32): the match x - 7 lies inside the right image
    assert np.median(band) < 0.5 and conf[10:-10, 10:32].mean() > 0.5
