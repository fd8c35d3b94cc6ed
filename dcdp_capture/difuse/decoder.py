"""UNet-style decoder with deep supervision.

Each block takes the coarser map, upsamples it x2 (bilinear, to the exact size of the next
skip, so odd sizes from the 'SAME'-padded encoder line up), reduces the channels (the default
widths halve from block to block), concatenates the skip, and applies conv3x3 -> BN -> PReLU.
Every block also has a small head (conv3x3 -> sigmoid) giving a one-channel prediction at its
resolution: the last one, at full resolution, is the output; the others feed the deep
supervision of the loss.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import Conv2dSame, ConvBnAct


class DecoderBlock(nn.Module):
    """(B, Cin, h, w) [+ skip (B, Cs, H, W)] -> features (B, Cout, H, W), prediction (B, 1, H, W)."""

    def __init__(self, cin: int, cskip: int, cout: int):
        super().__init__()
        self.reduce = Conv2dSame(cin, cout, 1)
        self.conv = ConvBnAct(cout + cskip, cout, 3, act="prelu")
        self.head = Conv2dSame(cout, 1, 3, bias=True)

    def forward(self, x: torch.Tensor, size, skip: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        x = F.interpolate(x, size=size, mode="bilinear", align_corners=False)
        x = self.reduce(x)
        if skip is not None:
            x = torch.cat([x, skip], 1)
        x = self.conv(x)
        return x, torch.sigmoid(self.head(x))


class UNetDecoder(nn.Module):
    """Decoder over ``len(skip_channels)`` skips, then one more block to the input resolution.

    Args:
        in_channels: channels of the bottleneck.
        skip_channels: skip widths, fine to coarse (as the encoders return them).
        channels: output width of each block, coarse to fine (``len(skip_channels) + 1``).

    ``forward(bottleneck, skips, out_size)`` -> predictions, full resolution first, then the
    intermediate ones from fine to coarse, each (B, 1, h_i, w_i) in (0, 1).
    """

    def __init__(self, in_channels: int, skip_channels: list[int], channels: tuple[int, ...]):
        super().__init__()
        if len(channels) != len(skip_channels) + 1:
            raise ValueError(f"decoder needs {len(skip_channels) + 1} widths, got {len(channels)}")
        cskips = list(reversed(skip_channels)) + [0]
        blocks = []
        cin = in_channels
        for cs, cout in zip(cskips, channels):
            blocks.append(DecoderBlock(cin, cs, cout))
            cin = cout
        self.blocks = nn.ModuleList(blocks)

    def forward(self, bottleneck: torch.Tensor, skips: list[torch.Tensor], out_size) -> list[torch.Tensor]:
        x = bottleneck
        preds = []
        coarse_to_fine = list(reversed(skips)) + [None]
        for block, skip in zip(self.blocks, coarse_to_fine):
            size = skip.shape[-2:] if skip is not None else out_size
            x, p = block(x, size, skip)
            preds.append(p)
        return preds[::-1]
