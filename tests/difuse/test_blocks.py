"""blocks.py: TensorFlow 'SAME' padding, the EfficientNet blocks, their shapes and export."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from torch.export import Dim, export

from dcdp_capture.difuse.blocks import (
    Conv2dSame,
    ConvBnAct,
    DepthwiseSeparable,
    InvertedResidual,
    ResidualConvModule,
    same_pad_amount,
)


@pytest.mark.parametrize("kernel,stride", [(3, 1), (5, 1), (3, 2), (5, 2), (1, 1), (2, 2)])
@pytest.mark.parametrize("size", [1, 2, 7, 16, 37])
def test_same_pad_amount_matches_tensorflow_formula(size, kernel, stride):
    # TensorFlow: out = ceil(n / s); pad = max((out - 1) * s + k - n, 0)
    expected = max((math.ceil(size / stride) - 1) * stride + kernel - size, 0)
    assert same_pad_amount(size, kernel, stride) == expected


@pytest.mark.parametrize("h,w", [(17, 16), (16, 17), (9, 9), (8, 8)])
@pytest.mark.parametrize("kernel", [3, 5])
def test_conv2d_same_stride2_pads_bottom_right_like_tf(h, w, kernel):
    conv = Conv2dSame(2, 3, kernel, stride=2)
    x = torch.randn(1, 2, h, w)
    out = conv(x)
    assert out.shape == (1, 3, math.ceil(h / 2), math.ceil(w / 2))
    # independent construction: total pad from the TF formula, the odd pixel at the end
    ph = max((math.ceil(h / 2) - 1) * 2 + kernel - h, 0)
    pw = max((math.ceil(w / 2) - 1) * 2 + kernel - w, 0)
    ref = F.conv2d(F.pad(x, [pw // 2, pw - pw // 2, ph // 2, ph - ph // 2]), conv.weight, stride=2)
    torch.testing.assert_close(out, ref)


def test_conv2d_same_stride1_is_symmetric_static_padding():
    conv = Conv2dSame(2, 2, 5, stride=1)
    assert not conv.dynamic and conv.padding == (2, 2)
    assert conv(torch.randn(1, 2, 11, 6)).shape == (1, 2, 11, 6)


def test_blocks_shapes_on_odd_sizes():
    x = torch.randn(2, 8, 13, 11)
    assert ConvBnAct(8, 4, 3, 2)(x).shape == (2, 4, 7, 6)
    assert DepthwiseSeparable(8, 8)(x).shape == (2, 8, 13, 11)
    assert InvertedResidual(8, 16, 5, 2)(x).shape == (2, 16, 7, 6)
    assert InvertedResidual(1, 4, 3, 2, hidden=8)(x[:, :1]).shape == (2, 4, 7, 6)
    assert ResidualConvModule(8)(x).shape == x.shape


def test_residual_only_when_shape_is_kept():
    assert InvertedResidual(8, 8, 3, 1).has_skip
    assert not InvertedResidual(8, 8, 3, 2).has_skip
    assert not InvertedResidual(8, 16, 3, 1).has_skip
    assert DepthwiseSeparable(8, 8).has_skip and not DepthwiseSeparable(8, 4).has_skip


def test_same_padding_exports_with_dynamic_sizes():
    # the padding amount must stay symbolic: one exported graph, correct for odd and even sizes
    conv = torch.nn.Sequential(Conv2dSame(2, 3, 3, stride=2), Conv2dSame(3, 3, 5, stride=2)).eval()
    ep = export(conv, (torch.randn(1, 2, 40, 33),), dynamic_shapes=({2: Dim.AUTO, 3: Dim.AUTO},))
    for h, w in [(40, 33), (21, 64), (17, 18)]:
        x = torch.randn(1, 2, h, w)
        torch.testing.assert_close(ep.module()(x), conv(x))
