"""DPNet and Baseline: early fusion of RGB and DP in one light encoder-decoder (issue 8).

DPNet (after Garg et al., "Learning Single Camera Depth Estimation using Dual-Pixels", ICCV
2019, whose DPNet takes the DP views as input channels) here takes the RGB image and both DP
views concatenated on channels (B, 5, H, W) -> a plain UNet: ``levels`` encoder stages, each
conv3x3 s2-BN-ReLU -> conv3x3-BN-ReLU with width ``width · 2^i`` (1/2 ... 1/32), and
``decoder.UNetDecoder`` (the DiFuse-Net decoder: bilinear x2, conv-BN-PReLU, sigmoid heads,
deep supervision) with skips from every encoder stage but the last. No attention, no
separate DP path: the network must find the DP disparity in its first convolutions.

Baseline = DPNet with convolutional layers added (the paper's Baseline: "adds convolutional
layers to DPNet"): ``convs_per_stage`` 12 instead of 2 at the same widths (preset ``"baseline"``
in configs.py), which brings it to DiFuse-Net's parameter count, so that a difference in accuracy
is not a difference in size. Each added layer is a conv3x3-BN-ReLU with an identity shortcut (our
choice: 50 plain layers more would hardly train). Checkpoints of the earlier, widened Baseline
(width 39, 2 convs per stage) keep their config and load as they were.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from ..errors import ConfigError
from .blocks import ConvBnAct, check_inputs
from .configs import replace_checked
from .decoder import UNetDecoder


@dataclass(frozen=True)
class DPNetConfig:
    variant: str = "dpnet"
    width: int = 16
    levels: int = 5
    convs_per_stage: int = 2  # the stride-2 conv and one more; further ones are residual (the Baseline)
    # recorded for the trainer and `predict` (the shards' DP axis); the network has no DP-specific layer
    dp_axis: str = "y"
    dp_sign: int = 1
    normalize_inputs: bool = True

    def __post_init__(self) -> None:
        if self.width < 4:
            raise ConfigError(f"DPNet width must be at least 4, not {self.width}.")
        if not 2 <= self.levels <= 7:
            raise ConfigError(f"DPNet levels must be 2 to 7, not {self.levels}.")
        if self.convs_per_stage < 2:
            raise ConfigError(f"DPNet needs at least 2 convolutions per stage, not {self.convs_per_stage}.")
        if self.dp_axis not in ("x", "y") or self.dp_sign not in (1, -1):
            raise ConfigError(f"dp_axis/dp_sign must be x|y and +1|-1, not {self.dp_axis!r}/{self.dp_sign!r}.")

    def widths(self) -> list[int]:
        return [self.width * 2 ** i for i in range(self.levels)]

    def replace(self, **overrides) -> "DPNetConfig":
        return replace_checked(self, "DPNet", **overrides)


class Residual(nn.Module):
    """x + f(x): the Baseline's added layers."""

    def __init__(self, body: nn.Module):
        super().__init__()
        self.body = body

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


class DPNet(nn.Module):
    """rgb (B, 3, H, W), dp_left, dp_right (B, 1, H, W) -> predictions, full resolution first,
    then 1/2 ... 1/2^(levels-1) (deep supervision), each (B, 1, h, w) in (0, 1)."""

    inputs = ("rgb", "dp_left", "dp_right")

    def __init__(self, config: DPNetConfig | None = None, **overrides):
        super().__init__()
        self.config = cfg = (config or DPNetConfig()).replace(**overrides)
        widths = cfg.widths()
        stages, cin = [], 5
        for w in widths:
            extra = [Residual(ConvBnAct(w, w, 3, 1, act="relu")) for _ in range(cfg.convs_per_stage - 2)]
            stages.append(nn.Sequential(ConvBnAct(cin, w, 3, 2, act="relu"), ConvBnAct(w, w, 3, 1, act="relu"), *extra))
            cin = w
        self.encoder = nn.ModuleList(stages)
        dec = list(reversed(widths[:-1])) + [max(8, widths[0] // 2)]
        self.decoder = UNetDecoder(widths[-1], widths[:-1], tuple(dec))

    def forward(self, rgb, dp_left=None, dp_right=None) -> list[torch.Tensor]:
        check_inputs(rgb, dp_left, dp_right, need_rgb=True, need_dp=True)
        x = torch.cat([rgb, dp_left, dp_right], 1)
        if self.config.normalize_inputs:
            x = (x - 0.5) / 0.5
        feats = []
        for stage in self.encoder:
            x = stage(x)
            feats.append(x)
        return self.decoder(feats[-1], feats[:-1], rgb.shape[-2:])
