"""WBiPAM: window bi-directional parallax attention between the left and right DP features.

DP disparity is a few pixels along one image axis, so attention is restricted to short
strips along that axis (DiFuse-Net, Swami et al. 2025, arXiv:2506.14709; the parallax
attention itself is PAM of Wang et al., CVPR 2019, "Learning Parallax Attention for Stereo
Image Super-Resolution").

Layout. Images stay upright (docs/design.md): the module takes ``axis`` ("x" | "y") and ``sign``
(+1 | -1) and maps its inputs into a canonical frame where the disparity runs along the last
axis (W) with positive sign: transpose H and W for ``axis="y"``, flip W for ``sign=-1``. All
of its layers, convolutions included, run in that frame and the result is mapped back, so
``WBiPAM(axis="y")(l, r) == WBiPAM(axis="x")(l.mT, r.mT).mT`` with the same weights.

Windows (``span``). The paper splits the maps into non-overlapping k x k windows and each window
into k strips of k x 1 along the disparity axis (P = H/k * W/k * k strips per image). Since
attention never couples two strips, that is the same as cutting every row of the canonical frame
into segments of k pixels: P = H * W/k (``span="window"``). The canonical W is zero-padded to the
next multiple of k above it (padded keys are masked out of the softmax, so the valid output does
not depend on the padding) and cropped back; the padding is never empty, so an exported graph
does not depend on W % k.

Non-overlapping strips do not see the DP range wherever a pixel sits: at 1/2 resolution a ±8
input px disparity is ±4, and no position of an 8-pixel strip has 4 neighbours on both sides; at
1/4 (±2) only half of them do. So the default is ``span="band"``, the overlapping form: every
pixel attends to the k + 1 pixels centred on it along the disparity axis (offsets −k/2 … k/2,
those off the map masked), one key more per query than a strip, and the range ±k/2 at every
position (tests/difuse/test_wbipam.py measures the reach of each span; the cost: docs/difuse.md).
``span="axis"`` is one strip per row (PAM's attention along the whole axis).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .blocks import ConvBnAct, ResidualConvModule


def to_canonical(x: torch.Tensor, axis: str, sign: int) -> torch.Tensor:
    """(B, C, H, W) upright -> canonical frame with the disparity along +W."""
    if axis == "y":
        x = x.transpose(-1, -2)
    if sign < 0:
        x = x.flip(-1)
    return x


def from_canonical(x: torch.Tensor, axis: str, sign: int) -> torch.Tensor:
    """Inverse of :func:`to_canonical`."""
    if sign < 0:
        x = x.flip(-1)
    if axis == "y":
        x = x.transpose(-1, -2)
    return x


def window_strips(x: torch.Tensor, k: int, n=None) -> torch.Tensor:
    """Cut (B, C, H, n * k) into strips: -> (B * H * n, k, C); n defaults to W // k.

    Passing n (= ceil(W / k) computed before padding) keeps the reshape provably exact for
    ``torch.export`` with symbolic H, W (no divisibility guard on W).
    """
    b, c, h, w = x.shape
    n = w // k if n is None else n
    x = x.reshape(b, c, h, n, k).permute(0, 2, 3, 4, 1)
    return x.reshape(b * h * n, k, c)


def merge_strips(s: torch.Tensor, b: int, h: int, n) -> torch.Tensor:
    """Inverse of :func:`window_strips`: (B * H * n, k, C) -> (B, C, H, n * k)."""
    k, c = s.shape[-2], s.shape[-1]
    return s.reshape(b, h, n, k, c).permute(0, 4, 1, 2, 3).reshape(b, c, h, n * k)


SPANS = ("band", "window", "axis")


def _masked_softmax(scores: torch.Tensor, valid: torch.Tensor, dim: int) -> torch.Tensor:
    # the dtype's lowest finite value, not -inf: a row with no valid key (the spare padded strip)
    # then gets uniform weights over zeros instead of NaN
    return torch.softmax(scores.masked_fill(~valid, torch.finfo(scores.dtype).min), dim=dim)


def strip_attention(q: torch.Tensor, key: torch.Tensor, valid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Bi-directional parallax attention inside strips.

    q, key: (P, k, C) from the left and right views; valid: (P, k) bool, False on padding.
    Returns A_lr = softmax(Q Kᵀ) over the right positions and A_rl = softmax((Q Kᵀ)ᵀ) over
    the left positions, both (P, k, k), rows summing to one (over the padding where a strip
    is all padding, whose output is cropped).
    """
    scores = q @ key.transpose(-1, -2)
    a_lr = _masked_softmax(scores, valid[:, None, :], -1)
    a_rl = _masked_softmax(scores.transpose(-1, -2), valid[:, None, :], -1)
    return a_lr, a_rl


def _shifted(x: torch.Tensor, radius: int) -> list[torch.Tensor]:
    """(B, C, H, W) -> 2R + 1 maps, the j-th holding x(·, x + j − R) (zero off the map)."""
    w = x.shape[-1]
    xp = F.pad(x, [radius, radius])
    return [xp[..., j:j + w] for j in range(2 * radius + 1)]


def band_attention(q: torch.Tensor, key: torch.Tensor, radius: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Bi-directional parallax attention in a band of ±``radius`` px along W (the canonical frame).

    q, key: (B, C, H, W). Returns A_lr, A_rl (B, 2R + 1, H, W): A_lr[:, j] is the weight the left
    pixel x gives the right pixel x + j − R (softmax over j of q(x)·k(x + j − R)), A_rl[:, j] the
    weight the right pixel x gives the left pixel x + j − R (softmax over j of q(x + j − R)·k(x));
    positions off the map get weight 0.
    """
    valid = torch.stack(_shifted(torch.ones_like(q[:, :1]), radius), 1)[:, :, 0] > 0.5
    s_lr = torch.stack([(q * k).sum(1) for k in _shifted(key, radius)], 1)
    s_rl = torch.stack([(qs * key).sum(1) for qs in _shifted(q, radius)], 1)
    return _masked_softmax(s_lr, valid, 1), _masked_softmax(s_rl, valid, 1)


def band_values(a: torch.Tensor, v: torch.Tensor, radius: int) -> torch.Tensor:
    """Σ_j a[:, j] · v(x + j − R): attention (B, 2R + 1, H, W) applied to values (B, C, H, W)."""
    return sum(a[:, j:j + 1] * vs for j, vs in enumerate(_shifted(v, radius)))


class WBiPAM(nn.Module):
    """Window bi-directional parallax attention module.

    Args:
        channels: C of both inputs and of the outputs.
        window: k, the strip length along the disparity axis (the paper's window size); the band
            of ``span="band"`` is ±k/2 (k + 1 keys; k // 2 on each side).
        axis, sign: where the DP disparity runs in the upright image (see module docstring).
        values: "self" (the paper's equations, F_l^a = A_lr F_l, F_r^a = A_rl F_r; default) or
            "cross" (PAM's usual form, values from the other view: A_lr F_r, A_rl F_l).
        span: "band" (default), "window" (the paper's non-overlapping strips) or "axis".

    Shapes: f_l, f_r (B, C, H, W) -> f'_l, f'_r (B, C, H, W); with ``return_attention`` also
    A_lr, A_rl in the canonical frame (H_c, W_c): (B, k // 2 * 2 + 1, H_c, W_c) for "band"
    (band_attention), (B * H_c * n, k, k) with n = W_c // k + 1 strips per row for "window"
    (k = W_c, n = 2 for "axis").
    """

    def __init__(self, channels: int, window: int = 8, axis: str = "y", sign: int = 1, values: str = "self",
                 span: str = "band"):
        super().__init__()
        if axis not in ("x", "y"):
            raise ValueError(f"WBiPAM axis must be 'x' or 'y', not {axis!r}")
        if sign not in (1, -1):
            raise ValueError(f"WBiPAM sign must be +1 or -1, not {sign!r}")
        if values not in ("self", "cross"):
            raise ValueError(f"WBiPAM values must be 'self' or 'cross', not {values!r}")
        if span not in SPANS:
            raise ValueError(f"WBiPAM span must be one of {', '.join(SPANS)}, not {span!r}")
        if window < 1:
            raise ValueError(f"WBiPAM window must be >= 1, not {window}")
        self.window, self.axis, self.sign, self.values, self.span = window, axis, sign, values, span
        self.resb = ResidualConvModule(channels)  # shared by both views (siamese)
        self.to_q = nn.Conv2d(channels, channels, 1)
        self.to_k = nn.Conv2d(channels, channels, 1)
        self.fuse = ConvBnAct(2 * channels, channels, 3, act="relu")

    def attend(self, q: torch.Tensor, key: torch.Tensor, v_l: torch.Tensor, v_r: torch.Tensor):
        """Canonical-frame attention: q, key, values (B, C, H, W) -> F_l^a, F_r^a (B, C, H, W), A_lr, A_rl."""
        if self.values == "cross":
            v_l, v_r = v_r, v_l
        if self.span == "band":
            radius = self.window // 2
            a_lr, a_rl = band_attention(q, key, radius)
            return band_values(a_lr, v_l, radius), band_values(a_rl, v_r, radius), a_lr, a_rl
        b, _, h, w = q.shape
        k = w if self.span == "axis" else self.window
        # strips per row: always pad by 1..k pixels (one spare strip when k divides W), since
        # a padding that is zero for some sizes and not for others would make an exported
        # graph specialise on W % k; the padded width is exactly n * k
        n = w // k + 1
        pad = n * k - w
        valid = window_strips(F.pad(torch.ones_like(q[:, :1]), [0, pad]), k, n)[..., 0] > 0.5
        q, key, v_l, v_r = (F.pad(t, [0, pad]) for t in (q, key, v_l, v_r))
        a_lr, a_rl = strip_attention(window_strips(q, k, n), window_strips(key, k, n), valid)
        att_l = merge_strips(a_lr @ window_strips(v_l, k, n), b, h, n)[..., :w]
        att_r = merge_strips(a_rl @ window_strips(v_r, k, n), b, h, n)[..., :w]
        return att_l, att_r, a_lr, a_rl

    def forward(self, f_l: torch.Tensor, f_r: torch.Tensor, return_attention: bool = False):
        if f_l.ndim != 4 or f_l.shape != f_r.shape:
            raise ValueError(f"WBiPAM needs two (B, C, H, W) maps of one shape, got {tuple(f_l.shape)} and {tuple(f_r.shape)}")
        x_l = to_canonical(f_l, self.axis, self.sign)
        x_r = to_canonical(f_r, self.axis, self.sign)
        r_l, r_r = self.resb(x_l), self.resb(x_r)
        att_l, att_r, a_lr, a_rl = self.attend(self.to_q(r_l), self.to_k(r_r), r_l, r_r)
        out_l = from_canonical(self.fuse(torch.cat([att_l, x_l], 1)), self.axis, self.sign)
        out_r = from_canonical(self.fuse(torch.cat([att_r, x_r], 1)), self.axis, self.sign)
        if return_attention:
            return out_l, out_r, a_lr, a_rl
        return out_l, out_r
