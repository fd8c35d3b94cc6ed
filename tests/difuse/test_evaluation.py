"""difuse/evaluation.py: running the network at another input scale (eval and predict's --input-scale)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dcdp_capture.difuse.evaluation import predict_scaled
from dcdp_capture.difuse.model import create_model


class _Recorder(torch.nn.Module):
    """Returns each input's sum over channels, and records the size it was given."""

    inputs = ("rgb", "dp_left", "dp_right")

    def forward(self, rgb, dp_left, dp_right):
        self.seen = tuple(t.shape[-2:] for t in (rgb, dp_left, dp_right) if t is not None)
        return [dp_left - dp_right + rgb.mean(1, keepdim=True)]


def test_scale_one_is_the_plain_forward_pass():
    model = create_model("dp", dp_axis="x", dp_sign=1).eval()
    left, right = torch.rand(1, 1, 40, 56), torch.rand(1, 1, 40, 56)
    with torch.no_grad():
        assert torch.equal(predict_scaled(model, (None, left, right), 1.0), model(None, left, right)[0])


def test_the_network_sees_the_resampled_inputs_and_the_output_comes_back_at_their_size():
    rec = _Recorder()
    rgb, left, right = torch.rand(2, 3, 60, 80), torch.rand(2, 1, 60, 80), torch.rand(2, 1, 60, 80)
    out = predict_scaled(rec, (rgb, left, right), 0.3)
    assert rec.seen == ((18, 24),) * 3 and out.shape == (2, 1, 60, 80)
    small = [F.interpolate(t, size=(18, 24), mode="area") for t in (rgb, left, right)]
    expected = F.interpolate(small[1] - small[2] + small[0].mean(1, keepdim=True), size=(60, 80), mode="bilinear",
                             align_corners=False)
    assert torch.allclose(out, expected, atol=1e-6)
    # area averaging keeps a constant image's value; enlarging works too
    flat = torch.full((1, 1, 60, 80), 0.25)
    assert torch.allclose(predict_scaled(rec, (flat.expand(1, 3, 60, 80), flat, torch.zeros_like(flat)), 0.5), 2 * flat)
    assert predict_scaled(rec, (rgb, left, right), 1.5).shape == (2, 1, 60, 80) and rec.seen[0] == (90, 120)


def test_a_scale_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="input_scale"):
        predict_scaled(_Recorder(), (None, torch.rand(1, 1, 8, 8), torch.rand(1, 1, 8, 8)), 0.0)
