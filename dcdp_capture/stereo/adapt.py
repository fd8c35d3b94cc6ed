"""Adapting the stereo network to real images without ground truth (a session's pairs, or one pair).

The shipped network learnt on rendered scenes; a real rig sees other textures, noise and optics.
Following Tonioni et al. (*Unsupervised Adaptation for Deep Stereo*, ICCV 2017), a copy of its
weights is fine-tuned on the rectified pairs at hand with **proxy labels** from classical stereo:
OpenCV SGBM's disparities where its own left-right check passes (a sparse, mostly right set),
with an L1 loss over RAFT's iteration sequence, optionally plus a photometric reconstruction term
(SSIM + L1 of the right view warped by the estimate, Godard et al., CVPR 2017) and an edge-aware
smoothness term where there is no label. Nothing of any ground truth is used.

Crops are plain random crops at the scale the network will run at (``[adapt] augment`` adds the
training augmentation of stereo/augment.py, without its rescaling: photometric changes, the vertical
jitter, eraser patches; on the real pair it adapted less in the same steps). BatchNorm statistics stay
fixed (a batch of two crops of one scene would make poor statistics). A batch is a pure function of
(seed, step), so an interrupted adaptation resumed from its state file ends with the same weights.

    pairs = [AdaptPair(left, right, *proxy_labels(left, right, max_disp)) for ...]
    model = adapt(load_model(path), pairs, AdaptConfig(), state_path=..., progress=print)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..config import AdaptConfig
from ..fsutil import atomic_path
from .augment import AugmentConfig, augment, random_crop
from .model import DcdpStereo, level_iters
from .train import sequence_loss

ITERS = (6, 3, 2)  # refinement steps per level while adapting (as in training)
GAMMA = 0.9  # sequence-loss decay
WEIGHT_DECAY = 1e-5
CKPT_EVERY = 25  # steps between state saves


@dataclass(frozen=True)
class AdaptPair:
    """One rectified pair at the stereo scale with its proxy labels."""

    left: np.ndarray  # (H, W, 3) uint8
    right: np.ndarray
    proxy: np.ndarray  # (H, W) float32 px
    valid: np.ndarray  # (H, W) bool: where the proxy is trusted


def proxy_labels(left: np.ndarray, right: np.ndarray, max_disp: int) -> tuple[np.ndarray, np.ndarray]:
    """SGBM (no WLS) on a rectified pair: (disparity (H, W) float32, valid (H, W) bool where its
    left-right check, uniqueness test and speckle filter all pass)."""
    from .sgbm import sgbm_disparity

    disp, valid = sgbm_disparity(left, right, max_disp, wls=False)
    return disp, valid > 0


def _to_float(img: np.ndarray) -> np.ndarray:
    a = img.astype(np.float32) / 255.0
    return np.repeat(a[..., None], 3, axis=2) if a.ndim == 2 else a[..., :3]


def make_adapt_batch(pairs: Sequence[AdaptPair], cfg: AdaptConfig, step: int) -> dict[str, torch.Tensor]:
    """Batch ``step``: left/right (B, 3, h, w) in [0, 1], proxy (B, 1, h, w), valid (B, 1, h, w) bool."""
    aug = AugmentConfig(crop=cfg.crop, scale_prob=0.0)
    out: dict[str, list[np.ndarray]] = {"left": [], "right": [], "proxy": [], "valid": []}
    for j in range(cfg.batch):
        rng = np.random.default_rng([cfg.seed, step, j])
        p = pairs[int(rng.integers(len(pairs)))]
        sample = (_to_float(p.left), _to_float(p.right), p.proxy, p.valid)
        left, right, proxy, valid = augment(*sample, rng, aug) if cfg.augment else random_crop(*sample, cfg.crop, rng)
        out["left"].append(left.transpose(2, 0, 1))
        out["right"].append(right.transpose(2, 0, 1))
        out["proxy"].append(proxy[None])
        out["valid"].append(valid[None])
    return {k: torch.from_numpy(np.ascontiguousarray(np.stack(v))) for k, v in out.items()}


def _ssim_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 over 3x3 windows, (B, C, H, W) -> (B, 1, H, W)."""
    c1, c2 = 0.01**2, 0.03**2
    mx, my = F.avg_pool2d(x, 3, 1, 1), F.avg_pool2d(y, 3, 1, 1)
    sx = F.avg_pool2d(x * x, 3, 1, 1) - mx * mx
    sy = F.avg_pool2d(y * y, 3, 1, 1) - my * my
    sxy = F.avg_pool2d(x * y, 3, 1, 1) - mx * my
    ssim = (2 * mx * my + c1) * (2 * sxy + c2) / ((mx * mx + my * my + c1) * (sx + sy + c2))
    return ((1 - ssim) / 2).clamp(0, 1).mean(1, keepdim=True)


def warp_right_to_left(right: torch.Tensor, disp: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The right view sampled at x - d: (B, C, H, W) and (B, 1, H, W) -> (warped, inside-the-image mask)."""
    b, _, h, w = disp.shape
    xs = torch.arange(w, dtype=disp.dtype, device=disp.device).view(1, 1, 1, w) - disp
    ys = torch.arange(h, dtype=disp.dtype, device=disp.device).view(1, 1, h, 1).expand_as(xs)
    grid = torch.stack([2 * xs / max(w - 1, 1) - 1, 2 * ys / max(h - 1, 1) - 1], dim=-1)[:, 0]
    warped = F.grid_sample(right, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return warped, (xs >= 0).to(disp.dtype)


def photometric_loss(left: torch.Tensor, right: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """0.85 · (1 - SSIM) / 2 + 0.15 · L1 between the left view and the warped right view, inside the image."""
    warped, inside = warp_right_to_left(right, disp)
    err = 0.85 * _ssim_distance(left, warped) + 0.15 * (left - warped).abs().mean(1, keepdim=True)
    return (err * inside).sum() / inside.sum().clamp_min(1.0)


def smoothness_loss(disp: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
    """Edge-aware first-order smoothness of the mean-normalised disparity (Godard et al.)."""
    d = disp / (disp.mean((2, 3), keepdim=True) + 1e-3)
    gx = (d[..., :, 1:] - d[..., :, :-1]).abs() * torch.exp(-(image[..., :, 1:] - image[..., :, :-1]).abs().mean(1, keepdim=True) * 10)
    gy = (d[..., 1:, :] - d[..., :-1, :]).abs() * torch.exp(-(image[..., 1:, :] - image[..., :-1, :]).abs().mean(1, keepdim=True) * 10)
    return gx.mean() + gy.mean()


def adaptation_loss(preds: list[torch.Tensor], batch: dict[str, torch.Tensor], cfg: AdaptConfig) -> torch.Tensor:
    """Sequence L1 on the proxy labels, plus the self-supervised terms on every estimate (weighted as the sequence)."""
    loss = sequence_loss(preds, batch["proxy"], batch["valid"], GAMMA)
    if cfg.photometric_weight > 0 or cfg.smoothness_weight > 0:
        n = len(preds)
        for i, d in enumerate(preds):
            w = GAMMA ** (n - 1 - i)
            if cfg.photometric_weight > 0:
                loss = loss + w * cfg.photometric_weight * photometric_loss(batch["left"], batch["right"], d)
            if cfg.smoothness_weight > 0:
                loss = loss + w * cfg.smoothness_weight * smoothness_loss(d, batch["left"])
    return loss


def adapt(
    model: DcdpStereo,
    pairs: Sequence[AdaptPair],
    cfg: AdaptConfig,
    *,
    max_disp: int,
    device: str | torch.device = "cpu",
    state_path: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> DcdpStereo:
    """Fine-tune ``model`` (in place) on ``pairs``; returns it in eval mode.

    ``state_path``: where the weights, optimizer and step are kept every CKPT_EVERY steps and
    on Ctrl-C; an existing one is resumed. ``max_disp``: the search range at the pairs' scale.
    """
    say = progress or (lambda _m: None)
    if not pairs:
        raise ValueError("adaptation needs at least one pair")
    model = model.to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=WEIGHT_DECAY)
    step = 0
    state_path = Path(state_path) if state_path is not None else None
    if state_path is not None and state_path.exists():
        state = torch.load(state_path, map_location="cpu", weights_only=True)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        step = int(state["step"])
        say(f"adapt: resuming at step {step}/{cfg.steps}")

    def save() -> None:
        if state_path is not None:
            with atomic_path(state_path) as tmp:
                torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step}, tmp)

    i8, i4, i2 = level_iters(ITERS)
    model.eval()  # fixed BatchNorm statistics; gradients still flow
    t0, start = time.time(), step
    try:
        while step < cfg.steps:
            batch = {k: v.to(device) for k, v in make_adapt_batch(pairs, cfg, step).items()}
            preds = model(batch["left"], batch["right"], iters8=i8, iters4=i4, iters2=i2, max_disp=max_disp)
            loss = adaptation_loss(preds, batch, cfg)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            if step % CKPT_EVERY == 0:
                save()
            if step % 10 == 0 or step == cfg.steps:
                rate = (time.time() - t0) / (step - start)
                say(f"adapt: step {step}/{cfg.steps}  loss {loss.item():.3f}  {rate:.2f} s/step  "
                    f"eta {(cfg.steps - step) * rate / 60:.1f} min")
    except KeyboardInterrupt:
        save()  # nothing learnt is lost; the next run resumes
        raise
    save()
    return model.eval()
