"""Which rectified disparities to trust: left-right consistency first, texture where it is marginal.

Occluded pixels and the left margin (no match in the right view) fail a left-right check, and so
do most wrong matches; a weak texture (too little local contrast for a match to be distinctive)
only matters where that check is not conclusive. So, for a backend whose confidence is a
left-right disagreement (the network: c = exp(-|d_L - d_R| / sigma), sigma in stereo-scale px),
the disagreement is expressed in FULL-RESOLUTION px, independent of the stereo scale:

    trusted = lr_px <= [gt] max_lr_px
              or (lr_px <= [gt] max_lr_px_textured and texture >= [gt] min_texture)

A backend whose confidence is not a disagreement in px (SGBM: the WLS filter's confidence map)
keeps the plain rule: confidence >= [gt] min_confidence and texture >= [gt] min_texture.
Texture is the local grey-level standard deviation over ``window_px`` at the stereo scale.
"""

from __future__ import annotations

import numpy as np

from ..config import GtConfig
from ..stereo.texture import grey, texture_strength


def lr_disagreement_px(confidence: np.ndarray, sigma_px: float, scale: float) -> np.ndarray:
    """(H, W) left-right disagreement in full-resolution px from c = exp(-|Δ| / sigma) at the stereo scale."""
    with np.errstate(divide="ignore"):
        delta_small = -sigma_px * np.log(np.clip(confidence, 0.0, 1.0))  # inf where c = 0 (off-image)
    return (delta_small / scale).astype(np.float32)


def confident_mask(
    backend_confidence: np.ndarray,
    rectified_left: np.ndarray,
    gt: GtConfig,
    *,
    scale: float,
    lr_sigma_px: float | None,
    window_px: int = 7,
) -> tuple[np.ndarray, np.ndarray]:
    """Soft confidence in [0, 1] and the trusted-pixel mask, both (H, W) at the stereo scale.

    ``rectified_left`` is the rectified left image at the stereo ``scale``; ``lr_sigma_px`` the
    backend's disagreement scale (None: its confidence is not a px disagreement, see the module doc).
    The soft confidence (stored with each sample) is the backend's, damped where texture is weak.
    """
    texture = texture_strength(grey(rectified_left), window_px)
    textured = texture >= gt.min_texture
    conf = np.clip(backend_confidence, 0.0, 1.0) * np.clip(texture / max(gt.min_texture, 1e-6), 0.0, 1.0)
    if lr_sigma_px is None:
        trusted = (backend_confidence >= gt.min_confidence) & textured
    else:
        lr_px = lr_disagreement_px(backend_confidence, lr_sigma_px, scale)
        trusted = (lr_px <= gt.max_lr_px) | ((lr_px <= gt.max_lr_px_textured) & textured)
    return conf.astype(np.float32), trusted
