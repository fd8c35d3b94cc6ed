"""Convolution building blocks shared by the DiFuse-Net encoders, WBiPAM, fusion and decoder.

The RGB encoder must load checkpoints of timm's ``tf_efficientnet_lite3`` (weights ported from
TensorFlow), so its convolutions reproduce TensorFlow's 'SAME' padding: for stride 1 it is the
usual symmetric ``(k - 1) // 2``; for stride 2 the total padding depends on the input size,
``pad = max((ceil(n / s) - 1) * s + (k - 1) * d + 1 - n, 0)``, and the extra pixel goes to the
bottom/right. timm does this with ``math.ceil`` on Python ints (``Conv2dSame``); here the
amount is written in integer arithmetic only (``//``, ``+``, ``*``) so that it stays a
symbolic expression of H and W under ``torch.export`` / ONNX export with dynamic shapes.

Attribute names (``conv_dw``, ``bn1``, ``conv_pw``, ``bn2``, ``conv_pwl``, ``bn3``) follow timm's
EfficientNet blocks so that the checkpoint key mapping in ``pretrained.py`` is a pure prefix map.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

BN_EPS_TF = 1e-3  # TensorFlow's BatchNorm epsilon, used by the tf_ EfficientNet weights


def same_pad_amount(size, kernel: int, stride: int, dilation: int = 1):
    """Total TensorFlow 'SAME' padding along one axis of length ``size`` (int or SymInt).

    Equals ``max((ceil(size / stride) - 1) * stride + (kernel - 1) * dilation + 1 - size, 0)``;
    the ``max`` is never needed because callers guarantee ``(kernel - 1) * dilation + 1 >=
    stride`` (checked in ``Conv2dSame``), which keeps the expression branch-free for export.
    """
    ceil_div = (size + stride - 1) // stride
    return ceil_div * stride - size + (kernel - 1) * dilation + 1 - stride


class Conv2dSame(nn.Conv2d):
    """``nn.Conv2d`` with TensorFlow 'SAME' padding (static for stride 1, dynamic otherwise).

    Shapes: (B, Cin, H, W) -> (B, Cout, ceil(H / s), ceil(W / s)).
    """

    def __init__(self, cin: int, cout: int, kernel: int, stride: int = 1, groups: int = 1, bias: bool = False):
        self.dynamic = stride > 1
        if (kernel - 1) + 1 < stride:
            raise ValueError(f"kernel {kernel} smaller than stride {stride} is not supported")
        pad = 0 if self.dynamic else (kernel - 1) // 2
        super().__init__(cin, cout, kernel, stride, padding=pad, groups=groups, bias=bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.dynamic:
            k_h, k_w = self.kernel_size
            s_h, s_w = self.stride
            pad_h = same_pad_amount(x.shape[-2], k_h, s_h)
            pad_w = same_pad_amount(x.shape[-1], k_w, s_w)
            x = F.pad(x, [pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2])
        return super().forward(x)


def make_act(name: str, channels: int = 1) -> nn.Module:
    """Activation by name: 'relu6' (EfficientNet-Lite), 'relu', 'prelu' (decoder), 'none'."""
    if name == "relu6":
        return nn.ReLU6(inplace=True)
    if name == "relu":
        return nn.ReLU(inplace=True)
    if name == "prelu":
        return nn.PReLU(channels)
    if name == "none":
        return nn.Identity()
    raise ValueError(f"unknown activation {name!r}")


class ConvBnAct(nn.Sequential):
    """Conv ('SAME') -> BatchNorm -> activation. (B, Cin, H, W) -> (B, Cout, H/s, W/s)."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, act: str = "relu",
                 bn_eps: float = 1e-5):
        super().__init__()
        self.conv = Conv2dSame(cin, cout, kernel, stride)
        self.bn = nn.BatchNorm2d(cout, eps=bn_eps)
        self.act = make_act(act, cout)


class DepthwiseSeparable(nn.Module):
    """EfficientNet 'ds' block: depthwise k x k -> BN -> act -> pointwise -> BN (no act).

    Residual when stride 1 and Cin == Cout (timm's rule). (B, Cin, H, W) -> (B, Cout, H/s, W/s).
    """

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, act: str = "relu6",
                 bn_eps: float = BN_EPS_TF):
        super().__init__()
        self.has_skip = stride == 1 and cin == cout
        self.conv_dw = Conv2dSame(cin, cin, kernel, stride, groups=cin)
        self.bn1 = nn.BatchNorm2d(cin, eps=bn_eps)
        self.act1 = make_act(act, cin)
        self.conv_pw = Conv2dSame(cin, cout, 1)
        self.bn2 = nn.BatchNorm2d(cout, eps=bn_eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.bn2(self.conv_pw(self.act1(self.bn1(self.conv_dw(x)))))
        return x + y if self.has_skip else y


class InvertedResidual(nn.Module):
    """MobileNetV2 / EfficientNet 'ir' block without squeeze-excitation (as in EfficientNet-Lite).

    1x1 expand -> BN -> act -> k x k depthwise (stride s) -> BN -> act -> 1x1 project -> BN,
    residual when stride 1 and Cin == Cout. ``hidden`` overrides ``cin * expand`` (the DP
    encoder's first block starts from a single channel, where 6x expansion would give 6).
    (B, Cin, H, W) -> (B, Cout, ceil(H/s), ceil(W/s)).
    """

    def __init__(self, cin: int, cout: int, kernel: int = 3, stride: int = 1, expand: int = 6,
                 act: str = "relu6", bn_eps: float = BN_EPS_TF, hidden: int | None = None):
        super().__init__()
        mid = hidden if hidden is not None else cin * expand
        self.has_skip = stride == 1 and cin == cout
        self.conv_pw = Conv2dSame(cin, mid, 1)
        self.bn1 = nn.BatchNorm2d(mid, eps=bn_eps)
        self.act1 = make_act(act, mid)
        self.conv_dw = Conv2dSame(mid, mid, kernel, stride, groups=mid)
        self.bn2 = nn.BatchNorm2d(mid, eps=bn_eps)
        self.act2 = make_act(act, mid)
        self.conv_pwl = Conv2dSame(mid, cout, 1)
        self.bn3 = nn.BatchNorm2d(cout, eps=bn_eps)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.act1(self.bn1(self.conv_pw(x)))
        y = self.act2(self.bn2(self.conv_dw(y)))
        y = self.bn3(self.conv_pwl(y))
        return x + y if self.has_skip else y


class ResidualConvModule(nn.Module):
    """Residual block (PAM's ResB): conv3x3 -> BN -> ReLU -> conv3x3 -> BN, + input, ReLU.

    (B, C, H, W) -> (B, C, H, W).
    """

    def __init__(self, channels: int):
        super().__init__()
        self.body = nn.Sequential(
            ConvBnAct(channels, channels, 3, act="relu"),
            ConvBnAct(channels, channels, 3, act="none"),
        )
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(x + self.body(x))


def check_inputs(rgb: torch.Tensor | None, dp_left: torch.Tensor | None, dp_right: torch.Tensor | None,
                 need_rgb: bool, need_dp: bool) -> None:
    """Shapes checked once, at the model's entry: rgb (B, 3, H, W), DP views (B, 1, H, W)."""
    ref = None
    if need_rgb:
        if rgb is None or rgb.ndim != 4 or rgb.shape[1] != 3:
            raise ValueError(f"rgb must be (B, 3, H, W), got {None if rgb is None else tuple(rgb.shape)}")
        ref = (rgb.shape[0], rgb.shape[-2], rgb.shape[-1])
    if need_dp:
        for name, t in (("dp_left", dp_left), ("dp_right", dp_right)):
            if t is None or t.ndim != 4 or t.shape[1] != 1:
                raise ValueError(f"{name} must be (B, 1, H, W), got {None if t is None else tuple(t.shape)}")
            here = (t.shape[0], t.shape[-2], t.shape[-1])
            if ref is not None and here != ref:
                raise ValueError(f"{name} is {tuple(t.shape)} but the other inputs are (B, H, W) = {ref}")
            ref = here
