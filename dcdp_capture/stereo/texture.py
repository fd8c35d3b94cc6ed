"""Local texture of a grey image: how much contrast a match has to be distinctive.

Two places ask it the same question, so it lives here once: build-gt's trust rule (gt/confidence.py:
texture matters where the left-right check is marginal) and the fused backend (stereo/fused.py: in a
flat patch SGBM's left-right check and the census comparison carry no evidence).
"""

from __future__ import annotations

import cv2
import numpy as np


def texture_strength(gray: np.ndarray, window_px: int = 7) -> np.ndarray:
    """(H, W) local standard deviation of a grey image over ``window_px`` boxes, in the image's units ([0, 255])."""
    g = gray.astype(np.float32)
    k = (window_px, window_px)
    mean = cv2.boxFilter(g, -1, k)
    sq = cv2.boxFilter(g * g, -1, k)
    return np.sqrt(np.maximum(sq - mean * mean, 0.0))


def grey(img: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, 3) RGB -> (H, W) grey, the same dtype."""
    return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
