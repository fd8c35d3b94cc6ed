"""Building blocks of the stereo network: norm, residual blocks, encoder, ConvGRU, heads.

No normalisation here depends on the image at inference: BatchNorm is a fixed per-channel
affine map in eval mode (instance or group norm would not be), so a strip of an image gives
the same features as the whole image would and inference may tile safely. BatchNorm is
also the cheapest norm on a CPU (LayerNorm over channels cost ~20 % of a training step).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


class ResBlock(nn.Module):
    """Two 3x3 convs with a skip (RAFT's ResidualBlock)."""

    def __init__(self, cin: int, cout: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1, bias=False)
        self.norm1 = nn.BatchNorm2d(cout)
        self.norm2 = nn.BatchNorm2d(cout)
        self.skip = None
        if stride != 1 or cin != cout:
            self.skip = nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.norm1(self.conv1(x)))
        y = F.relu(self.norm2(self.conv2(y)))
        return F.relu((x if self.skip is None else self.skip(x)) + y)


class Trunk(nn.Module):
    """Shared backbone: image (B, 3, H, W) -> features at 1/2 (the stem), 1/4 (B, c4, H/4, W/4), 1/8.

    One trunk serves both views and the context branch (RAFT-Stereo's shared-backbone
    variant), which roughly halves the encoder cost on a CPU.
    """

    def __init__(self, dims: tuple[int, int, int]):
        super().__init__()
        c2, c4, c8 = dims
        self.stem = nn.Sequential(nn.Conv2d(3, c2, 7, stride=2, padding=3), nn.BatchNorm2d(c2), nn.ReLU(inplace=True))
        self.layer4 = nn.Sequential(ResBlock(c2, c4, stride=2), ResBlock(c4, c4))
        self.layer8 = nn.Sequential(ResBlock(c4, c8, stride=2), ResBlock(c8, c8))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x2 = self.stem(x)
        x4 = self.layer4(x2)
        return x2, x4, self.layer8(x4)


class ConvGRU(nn.Module):
    """ConvGRU whose gates also receive fixed context terms (RAFT-Stereo's update block)."""

    def __init__(self, hidden: int, inp: int):
        super().__init__()
        self.convz = nn.Conv2d(hidden + inp, hidden, 3, padding=1)
        self.convr = nn.Conv2d(hidden + inp, hidden, 3, padding=1)
        self.convq = nn.Conv2d(hidden + inp, hidden, 3, padding=1)

    def forward(self, h: torch.Tensor, ctx: tuple[torch.Tensor, ...], x: torch.Tensor) -> torch.Tensor:
        cz, cr, cq = ctx
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)) + cq)
        return torch.lerp(h, q, z)  # (1 - z) h + z q in one pass over memory


class MotionEncoder(nn.Module):
    """Correlation samples + current disparity -> GRU input (B, out, H, W), disparity kept last."""

    def __init__(self, corr_ch: int, out: int):
        super().__init__()
        c, d = out, max(8, out // 4)
        self.convc = nn.Sequential(nn.Conv2d(corr_ch, c, 1), nn.ReLU(inplace=True), nn.Conv2d(c, c - d, 3, padding=1))
        self.convd = nn.Sequential(nn.Conv2d(1, d, 7, padding=3), nn.ReLU(inplace=True), nn.Conv2d(d, d, 3, padding=1))
        self.conv = nn.Conv2d(c, out - 1, 3, padding=1)

    def forward(self, corr: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
        c = F.relu(self.convc(corr))
        d = F.relu(self.convd(disp))
        return torch.cat([F.relu(self.conv(torch.cat([c, d], dim=1))), disp], dim=1)


class UpdateBlock(nn.Module):
    """One refinement level: motion encoder, ConvGRU, disparity-update head."""

    def __init__(self, corr_ch: int, hidden: int, motion: int):
        super().__init__()
        self.motion = MotionEncoder(corr_ch, motion)
        self.gru = ConvGRU(hidden, motion)
        self.head = nn.Sequential(
            nn.Conv2d(hidden, hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(hidden, 1, 3, padding=1)
        )

    def forward(self, h, ctx, corr, disp):
        h = self.gru(h, ctx, self.motion(corr, disp))
        return h, self.head(h)


class ContextHead(nn.Module):
    """Trunk features of the left view -> initial hidden state and the GRU's gate contexts."""

    def __init__(self, cin: int, hidden: int):
        super().__init__()
        self.conv = nn.Sequential(nn.Conv2d(cin, cin, 3, padding=1), nn.ReLU(inplace=True))
        self.hidden = nn.Conv2d(cin, hidden, 3, padding=1)
        self.ctx = nn.Conv2d(cin, 3 * hidden, 1)  # cz, cr, cq for the GRU
        self.n = hidden

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
        x = self.conv(x)
        return torch.tanh(self.hidden(x)), tuple(torch.split(self.ctx(x), self.n, dim=1))


class MaskHead(nn.Module):
    """Weights for convex upsampling by `factor` (RAFT): (B, 9·factor², H, W)."""

    def __init__(self, hidden: int, factor: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(hidden, 2 * hidden, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(2 * hidden, 9 * factor * factor, 1)
        )

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return 0.25 * self.net(h)  # RAFT scales the mask to balance its gradients


def convex_upsample(disp: torch.Tensor, mask: torch.Tensor, factor: int) -> torch.Tensor:
    """(B, 1, h, w) disparity at 1/factor -> (B, 1, h·f, w·f) at full resolution, in full-res px.

    Each fine pixel is a convex combination (softmax weights) of its coarse 3x3 neighbourhood.
    """
    b, _, h, w = disp.shape
    mask = torch.softmax(mask.view(b, 1, 9, factor, factor, h, w), dim=2)
    # replicate padding: a border pixel must not blend with a zero disparity outside the image
    patches = F.unfold(F.pad(factor * disp, (1, 1, 1, 1), mode="replicate"), kernel_size=3).view(b, 1, 9, 1, 1, h, w)
    up = (mask * patches).sum(dim=2)  # (B, 1, f, f, h, w)
    return up.permute(0, 1, 4, 2, 5, 3).reshape(b, 1, h * factor, w * factor)
