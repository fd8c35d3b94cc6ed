"""A backend that takes from SGBM and from the network what each is trusted for.

On real pairs (docs/stereo.md) SGBM's own left-right check keeps most pixels with few errors, while
the network answers everywhere (occlusions, the left margin, weak texture) but errs more where the
scene is cluttered; where both answer and agree, both are usually right. So, per pixel:

    SGBM passes its left-right check and |d_sgbm - d_net| <= agree_px -> the mean of the two
    SGBM passes it, the two disagree -> the one whose 7x7 census transform matches the right view
                                        better over a 9x9 window, where the view is textured
    SGBM has no answer, or the two   -> the network's
      disagree in a flat patch (grey std over 7x7 < min_texture)

then a 3x3 median of the fused map (``despeckle``); the disagreement that build-gt's trust rule tests
(gt/confidence.py, a px disagreement with ``lr_sigma_px``) is |d_sgbm - d_net| where they agree or SGBM won, the network's own (left-right,
and the upside-down pass with the flip check) where the network won or SGBM had no answer. SGBM
passing its check is no proof that it is right (on the simulator it often is not), hence the match
cost; until 2026-12-18 SGBM won every disagreement (stereo.md has both rules' figures).

Why not in flat patches (2026-12-23): where the grey level barely varies (std over 7x7 below build-gt's
[gt] min_texture, 2 grey levels) the census codes are noise and SGBM's value is its smoothness prior
spread from elsewhere, so "SGBM passed and matched better" is no evidence there. On the simulated
pilots such pixels were three fifths of what fused lost against the network alone (the network,
whose prior is learnt, was right at most of them); on the real pairs they are 4-16 % of SGBM's wins.
Taking the network there lifts the pilots' kept share by ~1 point at a small cost on the real
pairs (docs/stereo.md, 2026-12-23).

Why the median: the rule picks between two sources pixel by pixel, so the fused map has 1-2 px steps
where the source changes and SGBM's own speckle, which build-gt's edge rule (resample.py: a spread
over 0.5 px under one output pixel marks a depth edge) reads as depth edges and drops. On the simulated
pilots that cost fused about 1 point of kept share (the build with every disparity trusted had no value
at 2.1 % of the truth's pixels, against 1.0 % for the network alone); the median halves the excess and
lowers the real pairs' errors a little (2026-12-23, build-gt.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np

from ..config import GtConfig
from .texture import grey, texture_strength

if TYPE_CHECKING:  # backends.get_backend builds this backend: no import back at run time
    from .backends import NetworkBackend

CENSUS_RADIUS = 3  # 7x7 window: 48 neighbours
COST_WINDOW_PX = 9
DESPECKLE_PX = 3  # median window of the fused map


@dataclass
class FusedBackend:
    network: NetworkBackend
    agree_px: float = 2.0  # px at the input scale
    min_texture: float = GtConfig.min_texture  # grey std over 7x7 below which SGBM never wins
    name: str = field(init=False)
    lr_sigma_px: float = field(init=False)

    def __post_init__(self) -> None:
        self.name = f"fused({self.network.name})"
        self.lr_sigma_px = self.network.lr_sigma_px

    @property
    def identity(self) -> str:
        from .sgbm import REVISION

        rule = f"agree{self.agree_px:g}:flat{self.min_texture:g}:median{DESPECKLE_PX}:census{CENSUS_RADIUS}w{COST_WINDOW_PX}"
        return f"fused:{rule}:sgbm-r{REVISION}:{self.network.identity}"

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        from .adapt import proxy_labels

        d_net, c_net = self.network.disparity(left, right, max_disp)
        d_sgbm, answered = proxy_labels(left, right, max_disp)
        wins = sgbm_wins(left, right, d_sgbm, d_net, self.min_texture)
        disp, conf = fuse(d_net, c_net, d_sgbm, answered, wins, self.agree_px, self.lr_sigma_px)
        return despeckle(disp), conf


def fuse(
    d_net: np.ndarray, c_net: np.ndarray, d_sgbm: np.ndarray, answered: np.ndarray, sgbm_wins: np.ndarray,
    agree_px: float, sigma_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) network disparity and confidence, SGBM disparity, where SGBM passed its check and where
    it wins a disagreement (the better match, in texture) -> (fused disparity, confidence
    exp(-disagreement / sigma_px)); the module docstring has the rule (``sgbm_wins`` matters only where the two disagree)."""
    diff = np.abs(d_sgbm - d_net)
    agree = answered & (diff <= agree_px)
    sgbm_chosen = answered & ~agree & sgbm_wins
    disp = np.where(agree, 0.5 * (d_sgbm + d_net), np.where(sgbm_chosen, d_sgbm, d_net))
    with np.errstate(divide="ignore"):
        own = -sigma_px * np.log(np.clip(c_net, 0.0, 1.0))  # inf where the network's check failed off-image
    delta = np.where(agree | sgbm_chosen, diff, own)
    return disp.astype(np.float32), np.exp(-delta / sigma_px).astype(np.float32)


def sgbm_wins(left: np.ndarray, right: np.ndarray, d_sgbm: np.ndarray, d_net: np.ndarray, min_texture: float) -> np.ndarray:
    """(H, W) bool: where SGBM's disparity matches the pair better than the network's (its census cost
    lower) and the left view is textured there (grey std over 7x7 >= ``min_texture``; flat: never)."""
    cost_sgbm, cost_net = census_costs(left, right, d_sgbm, d_net)
    return (cost_sgbm < cost_net) & (texture_strength(grey(left)) >= min_texture)


def despeckle(disp: np.ndarray, window_px: int = DESPECKLE_PX) -> np.ndarray:
    """(H, W) float32 disparity -> its ``window_px`` median: isolated values and one-pixel seams between
    the two sources go, edges between regions stay where they are."""
    return cv2.medianBlur(np.ascontiguousarray(disp, np.float32), window_px)


def census_costs(left: np.ndarray, right: np.ndarray, *disps: np.ndarray, window_px: int = COST_WINDOW_PX,
                 radius: int = CENSUS_RADIUS) -> list[np.ndarray]:
    """How badly each disparity map matches the pair: the Hamming distance between the left view's
    census transform ((2r+1)^2 - 1 bits: is each neighbour darker than the centre?) and that of the
    right view warped by the map (x_right = x_left - d), averaged over a ``window_px`` box. One (H, W)
    float32 per map, lower = better.

    The bits are compared one neighbour at a time and counted, never packed into codes: the same
    distance at a third of the time of uint64 codes (0.3 s against 0.9 s at 2000x1500, two maps).
    """
    if (2 * radius + 1) ** 2 - 1 > 255:
        raise ValueError(f"a census radius of {radius} has more neighbours than a uint8 count holds (radius <= 7)")
    gl, gr = (grey(v).astype(np.float32) for v in (left, right))
    h, w = gl.shape
    xx, yy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = [cv2.remap(gr, xx - d.astype(np.float32), yy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for d in disps]
    pad = lambda a: cv2.copyMakeBorder(a, radius, radius, radius, radius, cv2.BORDER_REPLICATE)  # noqa: E731
    padded_left, padded_warped = pad(gl), [pad(v) for v in warped]
    counts = [np.zeros((h, w), np.uint8) for _ in disps]
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dy == 0 and dx == 0:
                continue
            window = (slice(radius + dy, radius + dy + h), slice(radius + dx, radius + dx + w))
            left_bit = padded_left[window] < gl
            for count, padded, centre in zip(counts, padded_warped, warped):
                count += left_bit ^ (padded[window] < centre)
    return [cv2.boxFilter(c.astype(np.float32), -1, (window_px, window_px), borderType=cv2.BORDER_REFLECT) for c in counts]
