"""A backend that takes from SGBM and from the network what each is trusted for.

On real pairs (docs/stereo.md) SGBM's own left-right check keeps most pixels with few errors, while
the network answers everywhere (occlusions, the left margin, weak texture) but errs more where the
scene is cluttered; where both answer and agree, both are usually right. So, per pixel:

    SGBM passes its left-right check and |d_sgbm - d_net| <= agree_px -> the mean of the two
    SGBM passes it, the two disagree -> the one whose 7x7 census transform matches the right view
                                        better over a 9x9 window
    SGBM has no answer               -> the network's

then a 3x3 median of the fused map (``despeckle``); the disagreement that build-gt's trust rule tests
(gt/confidence.py, a px disagreement with ``lr_sigma_px``) is |d_sgbm - d_net| where they agree or SGBM won, the network's own (left-right,
and the upside-down pass with the flip check) where the network won or SGBM had no answer. SGBM
passing its check is no proof that it is right (on the simulator it often is not), hence the match
cost; until 2026-12-18 SGBM won every disagreement (stereo.md has both rules' figures).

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

if TYPE_CHECKING:  # backends.get_backend builds this backend: no import back at run time
    from .backends import NetworkBackend

CENSUS_RADIUS = 3  # 7x7 window: 48 neighbours, one uint64 code per pixel
COST_WINDOW_PX = 9
DESPECKLE_PX = 3  # median window of the fused map


@dataclass
class FusedBackend:
    network: NetworkBackend
    agree_px: float = 2.0  # px at the input scale
    name: str = field(init=False)
    lr_sigma_px: float = field(init=False)

    def __post_init__(self) -> None:
        self.name = f"fused({self.network.name})"
        self.lr_sigma_px = self.network.lr_sigma_px

    @property
    def identity(self) -> str:
        from .sgbm import REVISION

        return f"fused:agree{self.agree_px:g}:median{DESPECKLE_PX}:census{CENSUS_RADIUS}w{COST_WINDOW_PX}:sgbm-r{REVISION}:{self.network.identity}"

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        from .adapt import proxy_labels

        d_net, c_net = self.network.disparity(left, right, max_disp)
        d_sgbm, answered = proxy_labels(left, right, max_disp)
        cost_sgbm, cost_net = census_costs(left, right, d_sgbm, d_net)
        sgbm_wins = cost_sgbm < cost_net
        disp, conf = fuse(d_net, c_net, d_sgbm, answered, sgbm_wins, self.agree_px, self.lr_sigma_px)
        return despeckle(disp), conf


def fuse(
    d_net: np.ndarray, c_net: np.ndarray, d_sgbm: np.ndarray, answered: np.ndarray, sgbm_wins: np.ndarray,
    agree_px: float, sigma_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) network disparity and confidence, SGBM disparity, where SGBM passed its check and where
    its match is the better one -> (fused disparity, confidence exp(-disagreement / sigma_px)); the
    module docstring has the rule (``sgbm_wins`` matters only where the two disagree)."""
    diff = np.abs(d_sgbm - d_net)
    agree = answered & (diff <= agree_px)
    sgbm_chosen = answered & ~agree & sgbm_wins
    disp = np.where(agree, 0.5 * (d_sgbm + d_net), np.where(sgbm_chosen, d_sgbm, d_net))
    with np.errstate(divide="ignore"):
        own = -sigma_px * np.log(np.clip(c_net, 0.0, 1.0))  # inf where the network's check failed off-image
    delta = np.where(agree | sgbm_chosen, diff, own)
    return disp.astype(np.float32), np.exp(-delta / sigma_px).astype(np.float32)


def despeckle(disp: np.ndarray, window_px: int = DESPECKLE_PX) -> np.ndarray:
    """(H, W) float32 disparity -> its ``window_px`` median: isolated values and one-pixel seams between
    the two sources go, edges between regions stay where they are."""
    return cv2.medianBlur(np.ascontiguousarray(disp, np.float32), window_px)


def census_transform(gray: np.ndarray, radius: int = CENSUS_RADIUS) -> np.ndarray:
    """(H, W) grey -> (H, W) uint64 codes: bit k set where the k-th neighbour in the (2r+1)^2 window
    is darker than the centre (borders replicated); radius <= 3 (at most 64 neighbours)."""
    if (2 * radius + 1) ** 2 - 1 > 64:
        raise ValueError(f"a census radius of {radius} has more neighbours than a uint64 has bits (radius <= 3)")
    h, w = gray.shape
    padded = cv2.copyMakeBorder(gray, radius, radius, radius, radius, cv2.BORDER_REPLICATE)
    code = np.zeros((h, w), np.uint64)
    offsets = [(dy, dx) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1) if (dy, dx) != (0, 0)]
    for bit, (dy, dx) in enumerate(offsets):
        neighbour = padded[radius + dy : radius + dy + h, radius + dx : radius + dx + w]
        code |= (neighbour < gray).astype(np.uint64) << np.uint64(bit)
    return code


def census_costs(left: np.ndarray, right: np.ndarray, *disps: np.ndarray, window_px: int = COST_WINDOW_PX) -> list[np.ndarray]:
    """How badly each disparity map matches the pair: the Hamming distance between the left view's
    census codes and those of the right view warped by it (x_right = x_left - d), averaged over a
    ``window_px`` box. One (H, W) float32 per map, lower = better (the left codes computed once)."""
    gl, gr = ((cv2.cvtColor(v, cv2.COLOR_RGB2GRAY) if v.ndim == 3 else v).astype(np.float32) for v in (left, right))
    h, w = gl.shape
    xx, yy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    codes = census_transform(gl)
    out = []
    for disp in disps:
        warped = cv2.remap(gr, xx - disp.astype(np.float32), yy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        hamming = np.bitwise_count(codes ^ census_transform(warped)).astype(np.float32)
        out.append(cv2.boxFilter(hamming, -1, (window_px, window_px), borderType=cv2.BORDER_REFLECT))
    return out
