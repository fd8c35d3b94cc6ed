"""A backend that takes from SGBM and from the network what each is trusted for.

On real pairs (docs/stereo.md) SGBM's own left-right check keeps most pixels with few errors, while
the network answers everywhere (occlusions, the left margin, weak texture) but errs more where the
scene is cluttered; where both answer and agree, both are usually right. So, per pixel:

    SGBM passes its left-right check and |d_sgbm - d_net| <= agree_px -> the mean of the two
    SGBM passes it, the two disagree                                  -> SGBM's disparity
    SGBM has no answer                                                -> the network's

and the disagreement that build-gt's trust rule tests (gt/confidence.py, a px disagreement with
``lr_sigma_px``) is |d_sgbm - d_net| where SGBM answered, the network's own (left-right, and the
upside-down pass with the flip check) elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .backends import NetworkBackend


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

        return f"fused:agree{self.agree_px:g}:sgbm-r{REVISION}:{self.network.identity}"

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        from .adapt import proxy_labels

        d_net, c_net = self.network.disparity(left, right, max_disp)
        d_sgbm, answered = proxy_labels(left, right, max_disp)
        return fuse(d_net, c_net, d_sgbm, answered, self.agree_px, self.lr_sigma_px)


def fuse(
    d_net: np.ndarray, c_net: np.ndarray, d_sgbm: np.ndarray, answered: np.ndarray, agree_px: float, sigma_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) network disparity and confidence, SGBM disparity and where it passed its check ->
    (fused disparity, confidence exp(-disagreement / sigma_px)); the module docstring has the rule."""
    diff = np.abs(d_sgbm - d_net)
    agree = answered & (diff <= agree_px)
    disp = np.where(agree, 0.5 * (d_sgbm + d_net), np.where(answered, d_sgbm, d_net))
    with np.errstate(divide="ignore"):
        own = -sigma_px * np.log(np.clip(c_net, 0.0, 1.0))  # inf where the network's check failed off-image
    delta = np.where(answered, diff, own)
    return disp.astype(np.float32), np.exp(-delta / sigma_px).astype(np.float32)
