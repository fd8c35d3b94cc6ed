"""The network's pieces: shapes, the correlation samplers, convex upsampling, the registry."""

from __future__ import annotations

import pytest
import torch

from dcdp_capture.devices import count_parameters
from dcdp_capture.errors import DcdpError
from dcdp_capture.stereo.blocks import convex_upsample
from dcdp_capture.stereo.corr import CostVolume1D, local_corr_2d
from dcdp_capture.stereo.model import VARIANTS, create_model, get_config

torch.set_num_threads(1)


def test_forward_shapes_training_and_inference():
    torch.manual_seed(0)
    model = create_model("dcdp-stereo-xs")
    left, right = torch.rand(2, 3, 48, 64), torch.rand(2, 3, 48, 64)
    preds = model(left, right, iters8=2, iters4=3)
    assert len(preds) == 5 and all(p.shape == (2, 1, 48, 64) for p in preds)
    model.eval()
    with torch.no_grad():
        final = model(left, right, all_iters=False)
    assert len(final) == 1 and final[0].shape == (2, 1, 48, 64) and torch.isfinite(final[0]).all()


def test_input_must_be_padded():
    with pytest.raises(ValueError, match="multiple of 8"):
        create_model("dcdp-stereo-xs")(torch.rand(1, 3, 50, 64), torch.rand(1, 3, 50, 64))


def test_registry_and_parameter_counts():
    counts = {name: count_parameters(create_model(name)) for name in VARIANTS}
    assert counts["dcdp-stereo-xs"] < counts["dcdp-stereo-s"] < counts["dcdp-stereo-m"]
    assert get_config("dcdp-stereo-s", iters8=3).iters8 == 3
    with pytest.raises(DcdpError, match="unknown stereo model variant"):
        get_config("raft-huge")


def test_cost_volume_peaks_at_the_true_shift():
    torch.manual_seed(1)
    fr = torch.randn(1, 16, 4, 40)
    d_true = 5
    fl = torch.zeros_like(fr)
    fl[..., d_true:] = fr[..., :-d_true]  # left(x) = right(x - d): a pure shift of d
    vol = CostVolume1D(fl, fr, n_disp=12, levels=2, radius=3)
    samples = vol(torch.full((1, 1, 4, 40), float(d_true)))  # (1, 2*7, 4, 40); level 0 first
    level0 = samples[:, :7, :, 10:]  # columns whose match is inside the image
    assert (level0.argmax(dim=1) == 3).all()  # offset 0 around the true disparity wins


def test_local_2d_window_finds_a_vertical_offset():
    torch.manual_seed(2)
    fr = torch.randn(1, 64, 20, 30)  # wide enough that a chance match never beats the true one
    # the left view sees the right one shifted by d = 3 horizontally and one row vertically
    fl = torch.zeros_like(fr)
    fl[:, :, :-1, 3:] = fr[:, :, 1:, :-3]
    corr = local_corr_2d(fl, fr, torch.full((1, 1, 20, 30), 3.0), rx=2, ry=1)  # (1, 15, 20, 30)
    best = corr[..., 2:-2, 5:-2].argmax(dim=1)
    # offsets are ordered dy-major: index = (dy + 1) * 5 + (dx + 2); dy = +1, dx = 0 -> 12
    assert (best == 12).all()


def _warped_corr(fl, fr, disp, rx, ry):
    """The local window's definition: one bilinear, zero-padded warp of the right features per offset."""
    import torch.nn.functional as F

    b, c, h, w = fl.shape
    ys, xs = torch.meshgrid(torch.arange(h, dtype=fl.dtype), torch.arange(w, dtype=fl.dtype), indexing="ij")
    x0, y0 = xs - disp[:, 0], ys.expand(b, h, w)
    out = []
    for dy in range(-ry, ry + 1):
        for dx in range(-rx, rx + 1):
            grid = torch.stack([2 * (x0 + dx) / (w - 1) - 1, 2 * (y0 + dy) / (h - 1) - 1], dim=-1)
            warped = F.grid_sample(fr, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
            out.append((fl * warped).sum(1))
    return torch.stack(out, dim=1) / c**0.5


@pytest.mark.parametrize("rx, ry", [(3, 1), (2, 2)])
def test_local_window_equals_bilinear_warps_with_zero_padding(monkeypatch, rx, ry):
    import dcdp_capture.stereo.corr as corr

    monkeypatch.setattr(corr, "CHUNK_ELEMENTS", 8 * 41 * 3)  # several row chunks, the last one short
    g = torch.Generator().manual_seed(4)
    fl = torch.randn(2, 8, 17, 41, generator=g, requires_grad=True)
    fr = torch.randn(2, 8, 17, 41, generator=g, requires_grad=True)
    # sub-pixel, negative and far out-of-image disparities: every border case of the zero padding
    disp = torch.rand(2, 1, 17, 41, generator=g) * 70 - 12
    disp[0, 0, 3, 5] = 7.0  # an integer match: the blend's weight is exactly 0
    fast, slow = local_corr_2d(fl, fr, disp, rx, ry), _warped_corr(fl, fr, disp, rx, ry)
    torch.testing.assert_close(fast, slow, atol=2e-5, rtol=1e-5)
    # training differentiates through both feature maps: the gradients agree too
    weights = torch.randn(fast.shape, generator=g)
    grads_fast = torch.autograd.grad((fast * weights).sum(), (fl, fr))
    grads_slow = torch.autograd.grad((slow * weights).sum(), (fl, fr))
    for a, b in zip(grads_fast, grads_slow):
        torch.testing.assert_close(a, b, atol=2e-5, rtol=1e-5)


def test_convex_upsampling_of_a_constant():
    d = torch.full((1, 1, 3, 5), 2.5)
    up = convex_upsample(d, torch.randn(1, 9 * 16, 3, 5), 4)
    assert up.shape == (1, 1, 12, 20)
    assert torch.allclose(up, torch.full_like(up, 10.0))  # in full-resolution pixels


def test_half_level_variant_adds_its_estimates_and_can_be_skipped():
    torch.manual_seed(3)
    model = create_model("dcdp-stereo-xs2")
    left, right = torch.rand(1, 3, 48, 64), torch.rand(1, 3, 48, 64)
    preds = model(left, right, iters8=2, iters4=2, iters2=3)
    assert len(preds) == 7 and all(p.shape == (1, 1, 48, 64) for p in preds)
    model.eval()
    with torch.no_grad():
        assert len(model(left, right, all_iters=False)) == 1
        without = model(left, right, all_iters=False, iters2=0)[-1]
        quarter = model(left, right, all_iters=True, iters2=0)[-1]
    torch.testing.assert_close(without, quarter)  # iters2=0: the x4 estimate itself
    assert len(create_model("dcdp-stereo-xs")(left, right, iters8=2, iters4=2, iters2=5)) == 4  # ignored without the level


def test_half_level_starts_as_a_no_op_on_the_quarter_estimate(tmp_path):
    import torch.nn.functional as F

    from dcdp_capture.stereo.checkpoint import init_from, save_checkpoint

    torch.manual_seed(4)
    base = create_model("dcdp-stereo-xs").eval()
    left, right = torch.rand(1, 3, 48, 64), torch.rand(1, 3, 48, 64)
    with torch.no_grad():
        quarter = base(left, right, all_iters=False)[-1]
    save_checkpoint(tmp_path / "xs.pt", base)
    fine = create_model("dcdp-stereo-xs2")
    init_from(fine, tmp_path / "xs.pt")
    with torch.no_grad():
        out = fine.eval()(left, right, all_iters=False)[-1]
    # zero update, uniform upsampling weights: the x4 estimate pooled to 1/2 and spread back
    expected = convex_upsample(0.5 * F.avg_pool2d(quarter, 2), torch.zeros(1, 36, 24, 32), 2)
    torch.testing.assert_close(out, expected, atol=1e-5, rtol=0)
