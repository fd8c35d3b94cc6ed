"""Correlation for the two refinement levels.

Coarse level (1/8): a 1D cost volume over a bounded disparity range, pooled into a pyramid
along the disparity axis and sampled around the current estimate (RAFT-Stereo's CorrBlock1D,
but limited to [0, max_disp] instead of all pairs, so memory is O(H·W·max_disp/512)).

Fine levels (1/4, 1/2): a local 2D window around the current match (x - d + dx, y + dy),
computed on the fly (CREStereo's local search) from whole-column dot products and one linear
blend, not one bilinear warp per offset (see local_corr_2d). The vertical offsets dy let the
network see a match that rectification left a few pixels above or below the scanline.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class CostVolume1D:
    """left·right(x - d) / sqrt(C) for d = 0..n-1 at one scale, as a pyramid over d.

    fl, fr: (B, C, H, W). The volume is stored as (B·H·W, 1, 1, n) per level.
    """

    def __init__(self, fl: torch.Tensor, fr: torch.Tensor, n_disp: int, levels: int, radius: int):
        b, c, h, w = fl.shape
        n_disp = max(2, min(n_disp, w))
        vol = fl.new_zeros(b, n_disp, h, w)
        for d in range(n_disp):  # a loop keeps peak memory at one (B, C, H, W) product
            if d == 0:
                vol[:, 0] = (fl * fr).sum(1)
            else:
                vol[:, d, :, d:] = (fl[..., d:] * fr[..., :-d]).sum(1)
        vol = vol / c**0.5
        vol = vol.permute(0, 2, 3, 1).reshape(b * h * w, 1, 1, n_disp)
        self.pyramid = [vol]
        for _ in range(levels - 1):
            if self.pyramid[-1].shape[-1] < 4:
                break
            self.pyramid.append(F.avg_pool2d(self.pyramid[-1], (1, 2), stride=(1, 2)))
        self.levels, self.radius, self.shape = levels, radius, (b, h, w)

    @property
    def channels(self) -> int:
        return self.levels * (2 * self.radius + 1)

    def __call__(self, disp: torch.Tensor) -> torch.Tensor:
        """disp (B, 1, H, W) at this scale -> samples (B, levels·(2r+1), H, W), zero outside [0, n)."""
        b, h, w = self.shape
        r = self.radius
        offsets = torch.arange(-r, r + 1, device=disp.device, dtype=disp.dtype)
        out = []
        for i in range(self.levels):
            # a level that could not be pooled (tiny range) repeats the last one
            vol = self.pyramid[min(i, len(self.pyramid) - 1)]
            n = vol.shape[-1]
            x = disp.permute(0, 2, 3, 1).reshape(-1, 1, 1, 1) / 2**i + offsets.view(1, 1, -1, 1)
            grid = torch.cat([2 * x / (n - 1) - 1, torch.zeros_like(x)], dim=-1)  # (BHW, 1, 2r+1, 2)
            s = F.grid_sample(vol, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
            out.append(s.view(b, h, w, -1))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous()


CHUNK_ELEMENTS = 1 << 19  # rows per chunk of the local window: about 2 MB per (C, rows, W) temporary


def local_corr_2d(fl: torch.Tensor, fr: torch.Tensor, disp: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """Correlation of left pixels with right pixels around their current match.

    fl, fr: (B, C, H, W); disp (B, 1, H, W) at this scale. Returns (B, (2ry+1)(2rx+1), H, W), dy-major:
    <fl(x, y), fr(x - d + dx, y + dy)> / sqrt(C), linear in x, zero outside the right image.

    Every offset (dx, dy) is an integer, so all of a pixel's samples share one fractional part: the
    dot products with the 2rx+2 whole columns around x - d are taken once, by gathering columns (no
    per-offset bilinear warp), and each sample is the linear blend of two neighbours. This equals
    ``grid_sample`` with bilinear weights and zero padding (to float rounding; grid_sample's own
    normalised coordinates are off by ~1e-4 px at 1000 px) at a fifth of its time on a CPU, and the
    rows are taken in chunks so that the temporaries stay in cache.
    """
    b, c, h, w = fl.shape
    pad = 1  # a zero column each side: a column off the image is clamped onto one, as zero padding reads 0
    x = torch.arange(w, device=fl.device, dtype=fl.dtype) - disp[:, 0]  # (B, H, W) sub-pixel match column
    x_floor = torch.floor(x)
    frac = (x - x_floor).unsqueeze(1)  # (B, 1, H, W), the same for every dx
    first = x_floor.long().unsqueeze(1) + (pad - rx)  # column x_floor - rx in the padded map
    right = F.pad(fr, (pad, pad, ry, ry))  # (B, C, H + 2ry, W + 2pad)
    last_col = w + 2 * pad - 1
    rows = max(1, CHUNK_ELEMENTS // max(1, c * w))
    chunks = []
    for y0 in range(0, h, rows):
        y1 = min(h, y0 + rows)
        left = fl[:, :, y0:y1]
        cols = [(first[:, :, y0:y1] + j).clamp_(0, last_col).expand_as(left) for j in range(2 * rx + 2)]
        t = frac[:, :, y0:y1]
        samples = []
        for k in range(2 * ry + 1):  # padded row y0 + k is image row y0 + k - ry: offset dy = k - ry
            band = right[:, :, y0 + k:y1 + k]
            dots = [(left * band.gather(3, col)).sum(1, keepdim=True) for col in cols]
            samples += [torch.lerp(dots[m], dots[m + 1], t) for m in range(2 * rx + 1)]
        chunks.append(torch.cat(samples, dim=1))
    return torch.cat(chunks, dim=2) / c**0.5
