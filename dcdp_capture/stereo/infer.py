"""Network inference at any size: padding, horizontal strips with overlap, LR confidence.

Rows of a rectified pair only match within the same scanline (± a few px), so an image can
be cut into full-width horizontal strips with an overlap and the strips run one at a time:
peak memory then grows with the strip, not with the image, and nothing a match needs is cut
away. Strips are blended linearly across the overlap.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from .model import STRIDE, DcdpStereo, level_iters
from .passes import run_passes

LR_SIGMA_PX = 1.0  # confidence = exp(-|left-right disagreement| / LR_SIGMA_PX), px of the input images


def to_tensor(img: np.ndarray) -> torch.Tensor:
    """(H, W) or (H, W, 3) uint8/uint16/float image -> (1, 3, H, W) float32 in [0, 1]."""
    a = np.asarray(img)
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535.0
    else:
        a = np.clip(a.astype(np.float32), 0.0, 1.0)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return torch.from_numpy(np.ascontiguousarray(a[..., :3].transpose(2, 0, 1)))[None]


def _pad(x: torch.Tensor) -> tuple[torch.Tensor, int, int]:
    """Pad right and bottom (edge replicate) to a multiple of STRIDE; left/top padding would shift d."""
    h, w = x.shape[-2:]
    ph, pw = (-h) % STRIDE, (-w) % STRIDE
    return (F.pad(x, (0, pw, 0, ph), mode="replicate") if ph or pw else x), h, w


@torch.no_grad()
def _run(model: DcdpStereo, left: torch.Tensor, right: torch.Tensor, max_disp: int, iters: tuple[int, ...] | None):
    lp, h, w = _pad(left)
    rp, _, _ = _pad(right)
    i8, i4, i2 = level_iters(iters)
    out = model(lp, rp, iters8=i8, iters4=i4, max_disp=max_disp, all_iters=False, iters2=i2)[-1]
    return out[0, 0, :h, :w]


def strip_windows(h: int, strip_h: int, overlap: int) -> list[tuple[int, int, np.ndarray]]:
    """Rows [y0, y1) of each strip and its blend weights (y1 - y0,), which sum to 1 on every row.

    Each strip's raw weight ramps up over ``overlap`` rows from an inner edge (image edges stay
    at full weight); the weights are then divided by their sum, so strips cross-fade.
    """
    if strip_h >= h:
        return [(0, h, np.ones(h, np.float32))]
    n = -(-(h - overlap) // (strip_h - overlap))
    starts = np.round(np.linspace(0, h - strip_h, n)).astype(int)
    raw, total = [], np.zeros(h, np.float64)
    for y0 in starts:
        y1 = y0 + strip_h
        r = np.arange(strip_h, dtype=np.float64)
        top = np.ones(strip_h) if y0 == 0 else np.minimum(1.0, (r + 1) / (overlap + 1))
        bottom = np.ones(strip_h) if y1 == h else np.minimum(1.0, (strip_h - r) / (overlap + 1))
        wgt = np.minimum(top, bottom)
        raw.append((int(y0), int(y1), wgt))
        total[y0:y1] += wgt
    return [(y0, y1, (wgt / total[y0:y1]).astype(np.float32)) for y0, y1, wgt in raw]


@torch.no_grad()
def predict_tensor(
    model: DcdpStereo,
    left: torch.Tensor,
    right: torch.Tensor,
    max_disp: int,
    *,
    strip_pixels: float = 4e6,
    overlap: int = 64,
    iters: tuple[int, ...] | None = None,
) -> torch.Tensor:
    """(1, 3, H, W) pair on the model's device -> (H, W) disparity (same device), in strips if large."""
    _, _, h, w = left.shape
    if h * w <= strip_pixels:
        return _run(model, left, right, max_disp, iters)
    strip_h = max(2 * overlap + STRIDE, int(strip_pixels // w) // STRIDE * STRIDE)
    acc = left.new_zeros(h, w)
    for y0, y1, ramp in strip_windows(h, strip_h, overlap):
        d = _run(model, left[..., y0:y1, :], right[..., y0:y1, :], max_disp, iters)
        acc[y0:y1] += d * torch.from_numpy(ramp).to(d)[:, None]
    return acc


def lr_confidence(disp_left: np.ndarray, disp_right: np.ndarray, sigma_px: float = LR_SIGMA_PX) -> np.ndarray:
    """Left-right consistency in [0, 1]: exp(-|dL(x) - dR(x - dL(x))| / sigma); 0 where x - dL is off-image.

    disp_left: (H, W) left-referenced; disp_right: (H, W) right-referenced (x_left = x_right + d).
    """
    h, w = disp_left.shape
    xs = np.arange(w, dtype=np.float32)[None, :] - disp_left
    inside = (xs >= 0) & (xs <= w - 1)
    x0 = np.clip(np.floor(xs).astype(np.int64), 0, w - 1)
    x1 = np.clip(x0 + 1, 0, w - 1)
    t = np.clip(xs - x0, 0.0, 1.0)
    rows = np.arange(h)[:, None]
    dr = (1 - t) * disp_right[rows, x0] + t * disp_right[rows, x1]
    conf = np.exp(-np.abs(disp_left - dr) / sigma_px)
    return np.where(inside, conf, 0.0).astype(np.float32)


def predict(
    model: DcdpStereo,
    left: np.ndarray,
    right: np.ndarray,
    max_disp: int | None = None,
    *,
    device: str | torch.device = "cpu",
    confidence: bool = True,
    strip_pixels: float = 4e6,
    iters: tuple[int, ...] | None = None,
    flip_check: bool = False,
    check_iters: tuple[int, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Disparity of a rectified pair with the network.

    left, right: (H, W[, 3]) images of the same size (uint8, uint16 or float in [0, 1]).
    Returns (disparity (H, W) float32 >= 0, dense and finite; confidence (H, W) float32 in
    [0, 1] from a second, mirrored right-referenced pass, or None without ``confidence``).

    ``flip_check``: one more pass on the pair turned upside down (rows reversed: the same stereo
    problem, other receptive fields); the disparity is the mean of the two, and the confidence
    counts the larger of the left-right and the two passes' disagreements: exp(-max(Δ_lr, Δ_flip) / σ).
    The passes are independent and run side by side on a CPU with threads to spare (:func:`run_passes`).
    ``check_iters``: the refinement steps of the left-right and upside-down passes where they differ
    from ``iters``: (8, 4, 0), without the 1/2 level, halves their cost ([gt] check_half_level;
    measured in docs/build-gt.md: the ground truth unchanged within noise, a third less time).
    """
    model = cpu_layout(model.to(device).eval())
    max_disp = int(max_disp or model.cfg.max_disp)
    lt, rt = to_tensor(left).to(device), to_tensor(right).to(device)

    def pass_(a: torch.Tensor, b: torch.Tensor, steps: tuple[int, ...] | None = iters) -> Callable[[], torch.Tensor]:
        return lambda: predict_tensor(model, a, b, max_disp, strip_pixels=strip_pixels, iters=steps)

    check_steps = check_iters or iters
    check_cost = pass_cost(model, check_steps) / pass_cost(model, iters)

    passes = {"left": pass_(lt, rt)}
    if flip_check:  # rows reversed
        passes["upside_down"] = pass_(lt.flip(-2), rt.flip(-2), check_steps)
    if confidence:  # the right view's disparity is the left-referenced problem of the mirrored pair
        passes["right"] = pass_(rt.flip(-1), lt.flip(-1), check_steps)
    out = run_passes(passes, lt.device, pass_pixels=min(float(lt.shape[-2] * lt.shape[-1]), strip_pixels),
                     costs={"left": 1.0, "upside_down": check_cost, "right": check_cost})
    disp_np = _clean(out["left"], max_disp)
    flipped = _clean(out["upside_down"].flip(-2), max_disp) if flip_check else None
    conf = None
    if confidence:
        conf = lr_confidence(disp_np, _clean(out["right"].flip(-1), max_disp))
        if flipped is not None:
            conf = np.minimum(conf, np.exp(-np.abs(disp_np - flipped) / LR_SIGMA_PX)).astype(np.float32)
    if flipped is not None:
        disp_np = ((disp_np + flipped) / 2).astype(np.float32)
    return disp_np, conf


def pass_cost(model: DcdpStereo, iters: tuple[int, ...] | None) -> float:
    """A pass's time relative to a whole one: the 1/2 level is half of it (5.1 s without it against
    10.4 s, 2000x1500, two threads, 2026-12-18), the rest of the steps' counts matter less."""
    skips_half = model.cfg.iters2 > 0 and iters is not None and len(iters) > 2 and iters[2] == 0
    return 0.5 if skips_half else 1.0


def cpu_layout(model: DcdpStereo) -> DcdpStereo:
    """On a CPU, the network's weights in channels-last layout (in place; the values are unchanged).

    oneDNN's convolutions of this network's narrow layers run 1.5-2.4x faster on channels-last
    tensors than on NCHW ones (one thread, 2026-12-18); the activations follow the weights' layout
    from the first convolution on, and the window correlation keeps the plain layout it gathers in
    (model._local_level).
    """
    if next(model.parameters()).device.type == "cpu":
        model.to(memory_format=torch.channels_last)
    return model


def _clean(disp: torch.Tensor, max_disp: int) -> np.ndarray:
    d = disp.float().cpu().numpy()
    d = np.nan_to_num(d, nan=0.0, posinf=float(max_disp), neginf=0.0)
    return np.clip(d, 0.0, float(max_disp)).astype(np.float32)
