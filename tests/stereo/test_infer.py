"""Inference at any size: padding, strips, dense finite output, left-right confidence."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcdp_capture.stereo.infer import lr_confidence, predict, strip_windows, to_tensor
from dcdp_capture.stereo.model import create_model

torch.set_num_threads(1)


@pytest.mark.parametrize("h,strip_h,overlap", [(100, 40, 8), (97, 40, 16), (1500, 600, 64), (50, 64, 8)])
def test_strip_weights_partition_every_row(h, strip_h, overlap):
    total = np.zeros(h)
    for y0, y1, w in strip_windows(h, strip_h, overlap):
        assert 0 <= y0 < y1 <= h and y1 - y0 == min(strip_h, h) and w.shape == (y1 - y0,)
        total[y0:y1] += w
    np.testing.assert_allclose(total, 1.0, atol=1e-6)


def test_predict_any_size_dense_finite_in_strips():
    torch.manual_seed(0)
    model = create_model("dcdp-stereo-xs")
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (45, 70, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    whole, conf = predict(model, left, right, 32)
    assert whole.shape == (45, 70) and whole.dtype == np.float32 and np.isfinite(whole).all() and (whole >= 0).all()
    assert conf.shape == (45, 70) and conf.dtype == np.float32 and conf.min() >= 0 and conf.max() <= 1
    strips, none = predict(model, left, right, 32, strip_pixels=70 * 24, confidence=False)
    assert none is None and strips.shape == (45, 70) and np.isfinite(strips).all()


def test_to_tensor_scales_every_input_kind():
    for img, top in ((np.full((4, 5, 3), 255, np.uint8), 1.0), (np.full((4, 5), 65535, np.uint16), 1.0),
                     (np.full((4, 5, 3), 0.25, np.float32), 0.25)):
        t = to_tensor(img)
        assert t.shape == (1, 3, 4, 5) and float(t.max()) == pytest.approx(top)


def test_lr_confidence_of_consistent_and_inconsistent_maps():
    dl = np.full((3, 20), 4.0, np.float32)
    conf = lr_confidence(dl, dl.copy())  # a fronto-parallel plane: both views agree
    assert (conf[:, 4:] == 1).all() and (conf[:, :4] == 0).all()  # x - d < 0 is not seen by the right view
    bad = lr_confidence(dl, dl + 3.0)
    assert np.allclose(bad[:, 4:], np.exp(-3.0))


def test_flip_check_averages_the_upside_down_pass_and_tightens_the_confidence():
    """On the shipped network and a real pair: the mean of the plain and the upside-down pass, and a
    confidence that also counts their disagreement (so never above the left-right one)."""
    from skimage.data import stereo_motorcycle

    from dcdp_capture.stereo.backends import get_backend
    from dcdp_capture.stereo.infer import LR_SIGMA_PX

    torch.set_num_threads(1)
    left, right, _ = stereo_motorcycle()
    left, right = left[200:296, 300:460], right[200:296, 300:460]  # a small crop keeps the test fast
    plain = get_backend("shipped")
    flip = get_backend("shipped", flip_check=True)
    assert flip.identity == plain.identity + ":flip"  # build-gt rebuilds when the setting changes
    d0, c0 = plain.disparity(left, right, 64)
    du, _ = plain.disparity(left[::-1].copy(), right[::-1].copy(), 64)
    d, c = flip.disparity(left, right, 64)
    np.testing.assert_allclose(d, (d0 + du[::-1]) / 2, atol=1e-4)
    np.testing.assert_allclose(c, np.minimum(c0, np.exp(-np.abs(d0 - du[::-1]) / LR_SIGMA_PX)), atol=1e-5)
    assert (c <= c0 + 1e-6).all() and (c < c0 - 1e-3).any()


def test_check_passes_without_the_half_level():
    """[gt] check_half_level = false: the plain pass as before, bit for bit; the left-right and the
    upside-down passes with steps (N8, N4, 0); a backend identity of its own."""
    from skimage.data import stereo_motorcycle

    from dcdp_capture.stereo.backends import get_backend
    from dcdp_capture.stereo.infer import LR_SIGMA_PX, predict_tensor

    torch.set_num_threads(1)
    left, right, _ = stereo_motorcycle()
    left, right = left[200:296, 300:460], right[200:296, 300:460]
    full = get_backend("shipped", check_half_level=True)
    cheap, cheap_flip = (get_backend("shipped", check_half_level=False, flip_check=f) for f in (False, True))
    assert cheap.identity == full.identity + ":checks-no-half" and cheap.check_iters == (8, 4, 0)
    d0, c0 = full.disparity(left, right, 64)
    d, c = cheap.disparity(left, right, 64)
    assert np.array_equal(d, d0) and not np.allclose(c, c0)  # no flip check: only the confidence changes
    lt, rt = to_tensor(left), to_tensor(right)

    def cheap_pass(a, b):
        return np.clip(predict_tensor(cheap.model, a, b, 64, iters=(8, 4, 0)).numpy(), 0, 64)  # (H, W)

    dr = cheap_pass(rt.flip(-1), lt.flip(-1))[:, ::-1]
    np.testing.assert_allclose(c, lr_confidence(d0, dr, LR_SIGMA_PX), atol=1e-5)
    du = cheap_pass(lt.flip(-2), rt.flip(-2))[::-1]
    df, cf = cheap_flip.disparity(left, right, 64)
    np.testing.assert_allclose(df, (d0 + du) / 2, atol=1e-4)
    np.testing.assert_allclose(cf, np.minimum(c, np.exp(-np.abs(d0 - du) / LR_SIGMA_PX)), atol=1e-5)
    # steps that skip the 1/2 level already: nothing to drop, the same passes and identity
    assert get_backend("shipped", iters=(8, 4, 0), check_half_level=False).check_iters is None


def test_passes_run_side_by_side_on_the_threads_torch_has(monkeypatch):
    """With two or more torch threads the passes run concurrently, one thread each here, and give what
    they give one after the other; torch's thread count is restored afterwards."""
    import threading

    from dcdp_capture.stereo import infer

    model = create_model("dcdp-stereo-xs").eval()
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (40, 64, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    sequential = predict(model, left, right, 32, flip_check=True)  # one thread (this module's setting)
    seen = []
    real = infer.predict_tensor

    def spy(*args, **kwargs):
        seen.append((threading.current_thread().name, torch.get_num_threads()))
        return real(*args, **kwargs)

    monkeypatch.setattr(infer, "predict_tensor", spy)
    torch.set_num_threads(3)
    try:
        side_by_side = predict(model, left, right, 32, flip_check=True)
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(1)
    assert len(seen) == 3 and all(name.startswith("dcdp-pass") and n == 1 for name, n in seen)
    for a, b in zip(sequential, side_by_side):
        np.testing.assert_allclose(a, b, atol=1e-5)
    # memory for one pass only: one after the other, on every thread
    from dcdp_capture.stereo import passes

    monkeypatch.setattr(passes, "available_memory_bytes", lambda: passes.PASS_BYTES_PER_PIXEL * 40 * 64 * 1.5)
    seen.clear()
    torch.set_num_threads(2)
    try:
        predict(model, left, right, 32, flip_check=True)
    finally:
        torch.set_num_threads(1)
    assert seen == [(threading.current_thread().name, 2)] * 3
