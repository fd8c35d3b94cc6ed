"""A learned error model for build-gt's mask: P(the stereo disparity is off by > 2 px) per pixel.

The left-right check alone cannot see a surface that the network gets wrong the same way in
both passes (a wide, nearly uniform plane given one wrong depth): the disagreement stays small.
What gives such a pixel away is its neighbourhood: how far it is from any texture, how well the
two views agree photometrically after warping, how the disparity and the disagreement vary
around it. A small dilated CNN (receptive field 63 px, ~10 k parameters) reads those per-pixel
features and returns the probability that the pixel's error exceeds 2 px, the bad-2 scale
(a confidence-from-features learner in the manner of Haeusler et al., CVPR 2013, and Poggi &
Mattoccia's learned confidences; no code from them).

It is trained for ONE stereo network's errors (its outputs are the input): the file records the
identity of the weights it was trained on, and :func:`error_model_for` uses it only with them.
Features are computed at the stereo scale; it was trained at scale 1 (simulated 1280x960
sessions, tools/train_gt_error_model.py) and predicts errors in stereo-scale px.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from .confidence import texture_strength

FEATURES = ("log1p_lr_px", "log1p_texture7", "log1p_texture15", "log1p_dist_to_texture_px",
            "log1p_photometric_residual", "log1p_disparity_range5_px")
FEATURE_VERSION = 1
ERROR_PX = 2.0  # what the model calls an error: |d - d_true| > 2 stereo-scale px
LR_CAP_PX = 64.0  # off-image (no match in the right view) and huge disagreements alike
TEXTURED = 2.0  # grey levels (7x7 std) that count as texture for the distance feature
SHIPPED_FILE = Path(__file__).resolve().parents[1] / "weights" / "gt_error_dcdp-stereo-s2.pt"


def error_features(rect_left: np.ndarray, rect_right: np.ndarray, disp: np.ndarray, lr_px: np.ndarray) -> np.ndarray:
    """Per-pixel features, (len(FEATURES), H, W) float32, all at the stereo scale.

    rect_left, rect_right: (H, W, 3) or (H, W) rectified images (uint8 range); disp: (H, W)
    left-referenced disparity (px); lr_px: (H, W) left-right disagreement (px, inf off-image).
    """
    h, w = disp.shape
    if rect_left.shape[:2] != (h, w) or rect_right.shape[:2] != (h, w) or lr_px.shape != (h, w):
        raise ValueError(f"error_features: images {rect_left.shape[:2]}, {rect_right.shape[:2]} and lr {lr_px.shape} "
                         f"must match the disparity's {(h, w)}")
    gray = [img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) for img in (rect_left, rect_right)]
    gl, gr = (g.astype(np.float32) for g in gray)
    t7, t15 = texture_strength(gl, 7), texture_strength(gl, 15)
    dist = cv2.distanceTransform((t7 < TEXTURED).astype(np.uint8), cv2.DIST_L2, 5)
    map_x = np.arange(w, dtype=np.float32)[None, :] - disp.astype(np.float32)
    map_y = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).copy()
    warped = cv2.remap(gr, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    photometric = cv2.boxFilter(np.abs(gl - warped), -1, (5, 5))
    k = np.ones((5, 5), np.uint8)
    d32 = disp.astype(np.float32)
    drange = cv2.dilate(d32, k) - cv2.erode(d32, k)
    lr = np.minimum(np.nan_to_num(lr_px, nan=LR_CAP_PX, posinf=LR_CAP_PX), LR_CAP_PX)
    return np.log1p(np.stack([lr, t7, t15, dist, photometric, drange])).astype(np.float32)


class ErrorNet(nn.Module):
    """(B, len(FEATURES), H, W) features -> (B, 1, H, W) logits of P(error > ERROR_PX)."""

    def __init__(self, width: int = 16, dilations: tuple[int, ...] = (2, 4, 8, 16)):
        super().__init__()
        layers: list[nn.Module] = [nn.Conv2d(len(FEATURES), width, 3, padding=1), nn.ReLU()]
        for d in dilations:  # growing dilation: a wide view (uniform planes are wide) for few weights
            layers += [nn.Conv2d(width, width, 3, padding=d, dilation=d), nn.ReLU()]
        layers.append(nn.Conv2d(width, 1, 1))
        self.net = nn.Sequential(*layers)
        self.width, self.dilations = width, tuple(dilations)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if features.ndim != 4 or features.shape[1] != len(FEATURES):
            raise ValueError(f"ErrorNet expects (B, {len(FEATURES)}, H, W) features, got {tuple(features.shape)}")
        return self.net(features)


@dataclass
class ErrorModel:
    """An ErrorNet with what it was trained for (``stereo_identity``) and its file's hash."""

    net: ErrorNet
    stereo_identity: str
    identity: str
    meta: dict[str, Any]

    @torch.no_grad()
    def probability(self, rect_left: np.ndarray, rect_right: np.ndarray, disp: np.ndarray, lr_px: np.ndarray) -> np.ndarray:
        """(H, W) float32 P(|d - d_true| > ERROR_PX) from the inputs of :func:`error_features`."""
        f = torch.from_numpy(error_features(rect_left, rect_right, disp, lr_px))[None]
        return torch.sigmoid(self.net.eval()(f))[0, 0].numpy().astype(np.float32)


def save_error_model(path: Path, net: ErrorNet, stereo_identity: str, meta: dict[str, Any]) -> None:
    from ..fsutil import atomic_path

    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    with atomic_path(Path(path)) as tmp:
        torch.save({"kind": "dcdp-gt-error-model", "feature_version": FEATURE_VERSION, "features": list(FEATURES),
                    "error_px": ERROR_PX, "width": net.width, "dilations": list(net.dilations),
                    "stereo_identity": stereo_identity, "state_dict": state, "meta": meta}, tmp)


def load_error_model(path: Path) -> ErrorModel:
    from ..errors import DcdpError
    from ..fsutil import sha256_file

    try:
        ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise DcdpError(f"cannot read the error model {path}: {exc}") from exc
    if not isinstance(ckpt, dict) or ckpt.get("kind") != "dcdp-gt-error-model":
        raise DcdpError(f"{path} is not a dcdp error model.")
    if ckpt.get("feature_version") != FEATURE_VERSION:
        raise DcdpError(f"{path} was made for error features v{ckpt.get('feature_version')}; this dcdp computes v{FEATURE_VERSION}.")
    net = ErrorNet(int(ckpt["width"]), tuple(ckpt["dilations"]))
    net.load_state_dict(ckpt["state_dict"])
    return ErrorModel(net.eval(), str(ckpt["stereo_identity"]), f"gt-error:sha256:{sha256_file(Path(path))}", ckpt.get("meta", {}))


def error_model_for(backend: Any, confidence: str) -> ErrorModel | None:
    """The shipped error model when ``[gt] confidence`` is "learned" and it was trained on this backend's
    weights; None otherwise (then the left-right rule decides: gt/confidence.py)."""
    if confidence != "learned" or not SHIPPED_FILE.is_file():
        return None
    model = load_error_model(SHIPPED_FILE)
    return model if model.stereo_identity == getattr(backend, "identity", None) else None


def fit_error_net(
    features: list[np.ndarray],
    errors_px: list[np.ndarray],
    *,
    steps: int = 1500,
    crop: int = 96,
    batch: int = 8,
    lr: float = 1e-3,
    seed: int = 0,
    progress=None,
) -> ErrorNet:
    """Train an ErrorNet on per-image features (C, H, W) and true errors (H, W) (NaN: no truth).

    Binary cross-entropy against ``error > ERROR_PX`` over the pixels with truth, on random
    ``crop`` x ``crop`` windows; Adam with a cosine-decaying rate; seeded (same inputs, same net).
    """
    if not features or len(features) != len(errors_px):
        raise ValueError("fit_error_net needs one error map per feature stack")
    g = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    net = ErrorNet()
    opt = torch.optim.Adam(net.parameters(), lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=lr * 0.02)
    f = [torch.from_numpy(x) for x in features]
    y = [torch.from_numpy(np.nan_to_num(e, nan=0.0) > ERROR_PX).float() for e in errors_px]
    v = [torch.from_numpy(np.isfinite(e)).float() for e in errors_px]
    for step in range(steps):
        xs, ys, vs = [], [], []
        for _ in range(batch):
            i = int(torch.randint(len(f), (1,), generator=g))
            h, w = y[i].shape
            y0 = int(torch.randint(max(1, h - crop + 1), (1,), generator=g))
            x0 = int(torch.randint(max(1, w - crop + 1), (1,), generator=g))
            xs.append(f[i][:, y0 : y0 + crop, x0 : x0 + crop])
            ys.append(y[i][None, y0 : y0 + crop, x0 : x0 + crop])
            vs.append(v[i][None, y0 : y0 + crop, x0 : x0 + crop])
        xb, yb, vb = torch.stack(xs), torch.stack(ys), torch.stack(vs)
        loss = (nn.functional.binary_cross_entropy_with_logits(net(xb), yb, reduction="none") * vb).sum() / vb.sum().clamp(min=1)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if progress and (step % 250 == 0 or step == steps - 1):
            progress(f"error model: step {step + 1}/{steps}, loss {float(loss.detach()):.4f}")
    return net.eval()
