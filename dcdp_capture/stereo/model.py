"""DCDP-Stereo: a small iterative stereo network (RAFT-Stereo layout, CREStereo local search).

    left, right (B, 3, H, W) in [0, 1], H and W multiples of 8
      -> shared trunk (both views)             features at 1/4 and 1/8
      -> context heads (left view)             GRU hidden state + gate contexts at 1/8, 1/4
      -> 1/8: bounded 1D cost-volume pyramid, `iters8` ConvGRU updates from d = 0
      -> x2 bilinear, 1/4: local 2D window (±rx, ±ry), `iters4` ConvGRU updates
      -> convex upsampling x4 -> disparity (B, 1, H, W) in full-resolution pixels
      -> variants with a 1/2 level (``iters2 > 0``): the x4 result pooled to 1/2, a local 2D
         window on 1/2-resolution features, `iters2` ConvGRU updates, convex upsampling x2

Sources (ideas, no code copied): Lipson et al., RAFT-Stereo (3DV 2021) for the shared
backbone, the 1D correlation pyramid, the context-gated ConvGRU, the sequence loss and convex
upsampling (from Teed & Deng, RAFT, ECCV 2020); Li et al., CREStereo (CVPR 2022) for the
coarse-to-fine cascade and the local 2D search window that tolerates vertical error.
Variants are dataclass configs in a registry (timm style): :func:`create_model`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import torch
import torch.nn as nn
import torch.nn.functional as F

from .blocks import ContextHead, MaskHead, ResBlock, Trunk, UpdateBlock, convex_upsample
from .corr import CostVolume1D, local_corr_2d

STRIDE = 8  # inputs are padded to a multiple of this


@dataclass(frozen=True)
class StereoConfig:
    """Architecture of one variant; stored in every checkpoint."""

    name: str
    dims: tuple[int, int, int] = (24, 48, 64)  # trunk channels at 1/2, 1/4, 1/8
    feat8: int = 64  # matching features at 1/8
    feat4: int = 32  # matching features at 1/4
    hidden8: int = 48
    hidden4: int = 32
    motion8: int = 48  # GRU input width
    motion4: int = 32
    corr_levels: int = 3
    corr_radius: int = 3
    local_rx: int = 3
    local_ry: int = 1  # ±1 row at 1/4 = ±4 full-res px of vertical search
    iters8: int = 8  # inference iteration counts (training uses fewer, see train.py)
    iters4: int = 4
    # the 1/2 level: none when iters2 == 0 (the default, so older checkpoints load unchanged)
    iters2: int = 0
    feat2: int = 16
    hidden2: int = 16
    motion2: int = 16
    local2_rx: int = 2
    local2_ry: int = 2  # ±2 rows at 1/2 = ±4 full-res px, as at 1/4
    max_disp: int = 256  # default cost-volume range, full-resolution px


VARIANTS: dict[str, StereoConfig] = {
    "dcdp-stereo-s": StereoConfig("dcdp-stereo-s"),
    # tests and smoke runs: the same layout, far fewer channels
    "dcdp-stereo-xs": StereoConfig(
        "dcdp-stereo-xs", dims=(8, 16, 16), feat8=16, feat4=8, hidden8=16, hidden4=16, motion8=16, motion4=16,
        corr_levels=2, corr_radius=2, local_rx=2, iters8=2, iters4=2, max_disp=64,
    ),
    "dcdp-stereo-m": StereoConfig(
        "dcdp-stereo-m", dims=(32, 64, 96), feat8=96, feat4=48, hidden8=96, hidden4=64, motion8=96, motion4=64
    ),
}
# -s with a 1/2 level: the finest estimate of -s is at 1/4, too coarse for thin structures
VARIANTS["dcdp-stereo-s2"] = replace(VARIANTS["dcdp-stereo-s"], name="dcdp-stereo-s2", iters2=3)
VARIANTS["dcdp-stereo-xs2"] = replace(VARIANTS["dcdp-stereo-xs"], name="dcdp-stereo-xs2", iters2=2, feat2=8, hidden2=8,
                                      motion2=12, local2_rx=1, local2_ry=1)
DEFAULT_VARIANT = "dcdp-stereo-s2"  # the shipped weights' layout
HALF_LEVEL_MODULES = ("res2", "proj2", "ctx2", "update2", "mask2")  # absent when iters2 == 0


class DcdpStereo(nn.Module):
    """The network; see the module docstring. ``forward`` returns every iteration's estimate."""

    def __init__(self, cfg: StereoConfig):
        super().__init__()
        self.cfg = cfg
        _, c4, c8 = cfg.dims
        self.trunk = Trunk(cfg.dims)
        self.proj8 = nn.Conv2d(c8, cfg.feat8, 1)
        self.proj4 = nn.Conv2d(c4, cfg.feat4, 1)
        self.ctx8 = ContextHead(c8, cfg.hidden8)
        self.ctx4 = ContextHead(c4, cfg.hidden4)
        self.update8 = UpdateBlock(cfg.corr_levels * (2 * cfg.corr_radius + 1), cfg.hidden8, cfg.motion8)
        self.update4 = UpdateBlock((2 * cfg.local_rx + 1) * (2 * cfg.local_ry + 1), cfg.hidden4, cfg.motion4)
        self.mask4 = MaskHead(cfg.hidden4, 4)
        if cfg.iters2 > 0:
            c2 = cfg.dims[0]
            self.res2 = ResBlock(c2, c2)  # the stem alone is one conv: give the 1/2 features some depth
            self.proj2 = nn.Conv2d(c2, cfg.feat2, 1)
            self.ctx2 = ContextHead(c2, cfg.hidden2)
            self.update2 = UpdateBlock((2 * cfg.local2_rx + 1) * (2 * cfg.local2_ry + 1), cfg.hidden2, cfg.motion2)
            self.mask2 = MaskHead(cfg.hidden2, 2)
            # start as a no-op refinement (zero update, uniform upsampling weights), so a network
            # fine-tuned from a -s checkpoint begins where that checkpoint ended
            for head in (self.update2.head[-1], self.mask2.net[-1]):
                nn.init.zeros_(head.weight)
                nn.init.zeros_(head.bias)

    def forward(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        iters8: int | None = None,
        iters4: int | None = None,
        max_disp: int | None = None,
        all_iters: bool = True,
        iters2: int | None = None,
    ) -> list[torch.Tensor]:
        """left, right (B, 3, H, W) in [0, 1] -> list of (B, 1, H, W) disparities, last = best.

        With ``all_iters`` (training) every update is returned at full resolution (coarse ones
        bilinearly upsampled) for the sequence loss; otherwise only the final estimate.
        """
        cfg = self.cfg
        iters8 = cfg.iters8 if iters8 is None else iters8
        iters4 = cfg.iters4 if iters4 is None else iters4
        iters2 = 0 if cfg.iters2 == 0 else (cfg.iters2 if iters2 is None else iters2)  # no 1/2 level: ignored
        max_disp = cfg.max_disp if max_disp is None else max_disp
        b, _, h, w = left.shape
        if h % STRIDE or w % STRIDE:
            raise ValueError(f"input size {w}x{h} is not a multiple of {STRIDE}; pad it (see stereo.infer)")
        x2, x4, x8 = self.trunk(torch.cat([left, right], dim=0) * 2 - 1)
        f8l, f8r = self.proj8(x8).split(b)
        f4l, f4r = self.proj4(x4).split(b)
        h8, c8 = self.ctx8(x8[:b])
        h4, c4 = self.ctx4(x4[:b])

        preds: list[torch.Tensor] = []
        volume = CostVolume1D(f8l, f8r, max_disp // 8 + 2, cfg.corr_levels, cfg.corr_radius)
        d8 = f8l.new_zeros(b, 1, h // 8, w // 8)
        for _ in range(iters8):
            d8 = d8.detach()  # RAFT: gradients do not flow through the sampling positions
            h8, delta = self.update8(h8, c8, volume(d8), d8)
            d8 = d8 + delta
            if all_iters:
                preds.append(8 * F.interpolate(d8, scale_factor=8, mode="bilinear", align_corners=False))
        d4 = 2 * F.interpolate(d8, scale_factor=2, mode="bilinear", align_corners=False)
        preds += _local_level(self.update4, self.mask4, 4, h4, c4, f4l, f4r, d4, iters4, cfg.local_rx, cfg.local_ry, all_iters)
        if not preds:  # iters4 == 0: the coarse estimate, bilinearly upsampled
            preds.append(8 * F.interpolate(d8, scale_factor=8, mode="bilinear", align_corners=False))
        if iters2 > 0:
            quarter = preds[-1] if all_iters else preds.pop()  # without all_iters only the finest estimate is returned
            preds += self._half_level(x2, quarter, b, iters2, all_iters)
        return preds

    def _half_level(self, x2: torch.Tensor, full: torch.Tensor, b: int, iters2: int, all_iters: bool) -> list[torch.Tensor]:
        """Refine the full-resolution estimate ``full`` (B, 1, H, W) at 1/2; returns full-res estimates."""
        cfg = self.cfg
        x2 = self.res2(x2)
        f2l, f2r = self.proj2(x2).split(b)
        h2, c2 = self.ctx2(x2[:b])
        d2 = 0.5 * F.avg_pool2d(full, 2)
        return _local_level(self.update2, self.mask2, 2, h2, c2, f2l, f2r, d2, iters2, cfg.local2_rx, cfg.local2_ry, all_iters)


def _local_level(update, mask, factor, hidden, ctx, fl, fr, d, iters, rx, ry, all_iters) -> list[torch.Tensor]:
    """``iters`` ConvGRU updates of ``d`` (B, 1, h, w) at 1/factor on a local 2D correlation window;
    returns the full-resolution estimates (every one with ``all_iters``, else the last)."""
    out = []
    fl, fr = fl.contiguous(), fr.contiguous()  # the window gathers along rows: plain layout, once per level
    for i in range(iters):
        d = d.detach()  # as at 1/8: no gradient through the sampling positions
        hidden, delta = update(hidden, ctx, local_corr_2d(fl, fr, d, rx, ry), d)
        d = d + delta
        if all_iters or i == iters - 1:
            out.append(convex_upsample(d, mask(hidden), factor))
    return out


def level_iters(iters: tuple[int, ...] | None) -> tuple[int | None, int | None, int | None]:
    """(N8, N4[, N2]) -> forward's (iters8, iters4, iters2); a missing count (or None) = the config's."""
    return (tuple(iters or ()) + (None, None, None))[:3]


def get_config(name: str, **overrides) -> StereoConfig:
    from ..errors import DcdpError

    if name not in VARIANTS:
        raise DcdpError(f"unknown stereo model variant '{name}' (known: {', '.join(sorted(VARIANTS))}).")
    return replace(VARIANTS[name], **overrides)


def create_model(name: str = DEFAULT_VARIANT, **overrides) -> DcdpStereo:
    """A freshly initialised network of variant ``name`` (fields of StereoConfig may be overridden)."""
    return DcdpStereo(get_config(name, **overrides))


def config_to_dict(cfg: StereoConfig) -> dict:
    return asdict(cfg)


def config_from_dict(d: dict) -> StereoConfig:
    """Tolerant of checkpoints from other versions: unknown keys are dropped, missing take defaults."""
    known = {f.name for f in fields(StereoConfig)}
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in known}
    return StereoConfig(**kwargs)
