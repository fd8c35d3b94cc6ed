"""Attention fusion of the DP features (left, right) with the RGB features at one scale.

DiFuse-Net (arXiv:2506.14709) fuses in the first two RGB stages: the three maps F'_l, F'_r
(from WBiPAM) and F_i (RGB) are concatenated (3C), two convolutions predict A_f, one weight
map per input (3 channels), each input is multiplied by its map, and a convolution module
turns the weighted maps into F'_ilr (C), which continues through the RGB encoder.

Our choices where the paper leaves room: the weights are a softmax over the three maps
(a per-pixel convex combination, so a branch can be switched off; "sigmoid" is the
alternative), and the weighted maps are concatenated (not summed) before the conv module,
so it still knows which modality each feature came from. ``inputs`` = 2 fuses (F'_l, F_i) only
(the unidirectional ablation, ablations.py).
"""

from __future__ import annotations

import torch
from torch import nn

from .blocks import Conv2dSame, ConvBnAct


def check_maps(maps: tuple[torch.Tensor, ...], inputs: int) -> None:
    if len(maps) != inputs:
        raise ValueError(f"this fusion takes {inputs} maps, got {len(maps)}")
    if any(m.shape != maps[0].shape for m in maps):
        raise ValueError(f"fusion inputs differ in shape: {', '.join(str(tuple(m.shape)) for m in maps)}")


class AttentionFusion(nn.Module):
    """(F'_l, F'_r, F_i), each (B, C, H, W) -> F'_ilr (B, C, H, W) [, A_f (B, n, H, W)], n = ``inputs``."""

    def __init__(self, channels: int, weights: str = "softmax", inputs: int = 3):
        super().__init__()
        if weights not in ("softmax", "sigmoid"):
            raise ValueError(f"fusion weights must be 'softmax' or 'sigmoid', not {weights!r}")
        self.weights, self.inputs = weights, inputs
        self.attn = nn.Sequential(
            ConvBnAct(inputs * channels, channels, 3, act="relu"),
            Conv2dSame(channels, inputs, 3, bias=True),
        )
        self.out = ConvBnAct(inputs * channels, channels, 3, act="relu")

    def forward(self, *maps: torch.Tensor, return_weights: bool = False):
        check_maps(maps, self.inputs)
        logits = self.attn(torch.cat(maps, 1))
        a_f = torch.softmax(logits, dim=1) if self.weights == "softmax" else torch.sigmoid(logits)
        weighted = torch.cat([m * a_f[:, i:i + 1] for i, m in enumerate(maps)], 1)
        out = self.out(weighted)
        return (out, a_f) if return_weights else out
