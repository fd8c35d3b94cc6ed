"""Training loss: scale-and-shift-invariant MAE on inverse depth + λ · gradient matching.

DP (and monocular) depth is only defined up to an affine map of inverse depth, so the
prediction is aligned to the ground truth per sample before it is compared (MiDaS, Ranftl
et al., TPAMI 2020, "Towards Robust Monocular Depth Estimation"):

    median (default, MiDaS):  p̂ = (p − med p) / mean|p − med p|, likewise ĝ,  r = p̂ − ĝ
    lstsq:                    (s, t) = argmin Σ m (s·p + t − g)²,  r = s·p + t − g
    L_ssi  = Σ m' |r| / Σ m        m' = m, or with ``trim`` = τ > 0 (MiDaS' ssitrim, τ = 0.2) m without
                                   each sample's largest τ share of |r|
    L_grad = Σ_k Σ m_k (|∇x r_k| + |∇y r_k|) / Σ m_k,   r_k, m_k = r, m sampled every 2^k px
    L      = L_ssi + λ · L_grad   (λ = 30 as in DiFuse-Net; K = 4 scales)

Sums run over the whole batch (MiDaS' batch-based reduction) so samples with more valid
pixels weigh more; a gradient counts only where both of its pixels are valid. With deep
supervision every decoder output is upsampled (bilinear) to the ground truth's size and the
losses are averaged with ``ds_weights``. MiDaS writes L_ssi with a factor 1/2; we leave it out
(so our λ = 30 weighs the gradient term as MiDaS' α = 15 would, relative to the data term).

Why median by default: least squares shrinks a noisy prediction toward the truth's mean
(s = cov / var → 0), so an almost constant output is a minimum that λ = 30 guards from the first
step; median / MAD alignment keeps every prediction at unit spread, and the DP cue is learned
(docs/train.md, "The loss's alignment").
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

_EPS = 1e-8


def _flat(x: torch.Tensor) -> torch.Tensor:
    return x.reshape(x.shape[0], -1)


def align_lstsq(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample least-squares scale and shift: pred, target, mask (B, 1, H, W) -> s, t (B,).

    Centred form (s = cov / var) for numerical stability; a sample with a constant
    prediction gets s = 0 and t = the mean target, never NaN.
    """
    p, g, m = _flat(pred), _flat(target), _flat(mask).to(pred.dtype)
    n = m.sum(1).clamp_min(1.0)
    p_mean = (m * p).sum(1) / n
    g_mean = (m * g).sum(1) / n
    pc, gc = p - p_mean[:, None], g - g_mean[:, None]
    var = (m * pc * pc).sum(1)
    cov = (m * pc * gc).sum(1)
    s = cov / var.clamp_min(_EPS)
    return s, g_mean - s * p_mean


def normalize_median(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """MiDaS' normalisation: (x − median) / mean absolute deviation, over the valid pixels."""
    flat = _flat(x)
    valid = _flat(mask) > 0
    med = flat.masked_fill(~valid, float("nan")).nanmedian(dim=1).values.nan_to_num(0.0)
    dev = (flat - med[:, None]).abs()
    mad = (dev * valid).sum(1) / valid.sum(1).clamp_min(1)
    shape = (-1,) + (1,) * (x.ndim - 1)
    return (x - med.view(shape)) / mad.clamp_min(_EPS).view(shape)


ALIGNMENTS = ("median", "lstsq")


def aligned_residual(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, alignment: str = "median") -> torch.Tensor:
    """r (B, 1, H, W) after the per-sample alignment ("lstsq" or "median")."""
    if alignment == "lstsq":
        s, t = align_lstsq(pred, target, mask)
        return pred * s.view(-1, 1, 1, 1) + t.view(-1, 1, 1, 1) - target
    if alignment == "median":
        return normalize_median(pred, mask) - normalize_median(target, mask)
    raise ValueError(f"alignment must be one of {ALIGNMENTS}, not {alignment!r}")


def trim_mask(residual: torch.Tensor, mask: torch.Tensor, trim: float) -> torch.Tensor:
    """``mask`` (B, 1, H, W) bool without each sample's largest ``trim`` share of |r| (MiDaS' ssitrim)."""
    if not 0.0 <= trim < 1.0:
        raise ValueError(f"trim must be a fraction in [0, 1), not {trim}")
    if trim == 0.0:
        return mask
    a = _flat(residual.detach().abs()).masked_fill(~_flat(mask), float("inf"))
    n_keep = (_flat(mask).sum(1).to(torch.float64) * (1.0 - trim)).floor().long()  # per sample
    order = a.argsort(dim=1).argsort(dim=1)  # rank of each pixel's |r| within its sample
    return mask & (order < n_keep[:, None]).view_as(mask)


def ssi_mae(residual: torch.Tensor, weight: torch.Tensor, trim: float = 0.0) -> torch.Tensor:
    """Σ w' |r| / Σ w over the batch; ``weight`` (B, 1, H, W) float, 0 where invalid; w' = w less
    the trimmed share of each sample (0 when nothing is valid)."""
    kept = trim_mask(residual, weight > 0, trim).to(residual.dtype) * weight
    return (kept * residual.abs()).sum() / weight.sum().clamp_min(1e-6)


def gradient_matching(residual: torch.Tensor, weight: torch.Tensor, scales: int = 4) -> torch.Tensor:
    """Multi-scale gradient matching of the aligned residual (MiDaS), summed over scales; a gradient
    weighs the lesser of its two pixels' weights (for a plain mask: 1 where both are valid)."""
    total = residual.new_zeros(())
    w_all = weight.to(residual.dtype)
    for k in range(scales):
        step = 2 ** k
        r, m = residual[..., ::step, ::step], w_all[..., ::step, ::step]
        mx = torch.minimum(m[..., :, 1:], m[..., :, :-1])
        my = torch.minimum(m[..., 1:, :], m[..., :-1, :])
        gx = (mx * (r[..., :, 1:] - r[..., :, :-1]).abs()).sum()
        gy = (my * (r[..., 1:, :] - r[..., :-1, :]).abs()).sum()
        total = total + (gx + gy) / m.sum().clamp_min(1e-6)
    return total


def ssi_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, lam: float = 30.0, scales: int = 4,
             alignment: str = "median", trim: float = 0.0,
             weight: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(L, L_ssi, L_grad) for one prediction; pred, target, mask (B, 1, H, W), mask > 0 valid.

    ``weight`` (B, 1, H, W) in [0, 1], optional: a per-pixel confidence that weighs both terms (pixels
    of weight 0 are invalid); the alignment uses every valid pixel alike.
    """
    if pred.shape != target.shape or mask.shape != target.shape or weight is not None and weight.shape != target.shape:
        shapes = f"pred {tuple(pred.shape)}, target {tuple(target.shape)}, mask {tuple(mask.shape)}"
        raise ValueError(shapes + (f" and weight {tuple(weight.shape)}" if weight is not None else "") + " differ")
    mask = mask > 0
    if weight is not None:
        mask = mask & (weight > 0)
    r = aligned_residual(pred, target, mask, alignment)
    r = torch.where(mask, r, torch.zeros_like(r))  # invalid pixels carry no value at all
    w = mask.to(r.dtype) if weight is None else mask.to(r.dtype) * weight.to(r.dtype).clamp(0.0, 1.0)
    l_ssi = ssi_mae(r, w, trim)
    l_grad = gradient_matching(r, w, scales) if lam else r.new_zeros(())
    return l_ssi + lam * l_grad, l_ssi, l_grad


def lam_schedule(lam: float, delay: float, step: int, total_steps: int) -> float:
    """λ at training ``step`` of ``total_steps``: 0 for the first ``delay`` fraction, then ``lam``.

    ``delay = 0`` is the paper's constant λ. The delay was the first fix for a DP cue that was not
    learned under least-squares alignment (docs/train.md, "Why the DP cue was not learned"); with the
    median alignment λ from the first step can learn it, but through `dcdp train` only in some runs,
    so the trainer's default is ``delay = 0.5`` ("The loss's alignment": 6 of 6 runs used the cue, 5 of 10 without the delay).
    It is a fraction of the run's length, as the learning-rate decay is: growing a run moves both.
    """
    if not 0.0 <= delay <= 1.0:
        raise ValueError(f"lam_delay must be a fraction in [0, 1], not {delay}")
    return 0.0 if step < delay * total_steps else float(lam)


class DeepSupervisionLoss(nn.Module):
    """SSI-MAE + λ · gradient matching over all decoder outputs.

    ``forward(preds, target, mask, weight=None)``: preds, a list of (B, 1, h_i, w_i) (full resolution
    first, as the models return them); target inverse depth, mask and the optional per-pixel
    confidence weight (B, 1, H, W).
    Returns (loss, {"loss", "ssi", "grad", "per_output": [...]}) with detached floats.
    """

    def __init__(self, lam: float = 30.0, scales: int = 4, alignment: str = "median",
                 ds_weights: tuple[float, ...] | None = None, trim: float = 0.0):
        super().__init__()
        if alignment not in ALIGNMENTS:
            raise ValueError(f"alignment must be one of {ALIGNMENTS}, not {alignment!r}")
        if not 0.0 <= trim < 1.0:
            raise ValueError(f"trim must be a fraction in [0, 1), not {trim}")
        self.lam, self.scales, self.alignment, self.ds_weights, self.trim = lam, scales, alignment, ds_weights, trim

    def forward(self, preds, target: torch.Tensor, mask: torch.Tensor, weight: torch.Tensor | None = None):
        if isinstance(preds, torch.Tensor):
            preds = [preds]
        weights = self.ds_weights or (1.0,) * len(preds)
        if len(weights) != len(preds):
            raise ValueError(f"{len(weights)} deep-supervision weights for {len(preds)} outputs")
        total = ssi_sum = grad_sum = target.new_zeros(())
        per_output = []
        for w, p in zip(weights, preds):
            if p.shape[-2:] != target.shape[-2:]:
                p = F.interpolate(p, size=target.shape[-2:], mode="bilinear", align_corners=False)
            loss, l_ssi, l_grad = ssi_loss(p, target, mask, self.lam, self.scales, self.alignment, self.trim, weight)
            total = total + w * loss
            ssi_sum, grad_sum = ssi_sum + w * l_ssi, grad_sum + w * l_grad
            per_output.append(float(loss.detach()))
        norm = float(sum(weights))
        total = total / norm
        parts = {"loss": float(total.detach()), "ssi": float(ssi_sum.detach()) / norm,
                 "grad": float(grad_sum.detach()) / norm, "per_output": per_output}
        return total, parts
