"""DP disparity axis and sign from the data: tile-wise cross-correlation of high-passed views.

Axis: the two DP views of a defocused scene differ by a shift along one image axis only. For
each textured tile, the normalised cross-correlation of the (log, high-passed) views is
evaluated at integer shifts along x and along y; the *gain* of an axis is the tile's best
correlation along it minus its correlation at zero shift, and its sub-pixel peak (parabola
through the best three shifts) is the tile's shift. The DP axis is the one with the larger
median |shift|; ``ratio`` (larger / smaller) says how clear that is.

Sign: along the DP axis, each tile's sub-pixel shift s of ``dp_right`` relative to ``dp_left``
(``right(p + s) = left(p)``) is compared with the ground truth in that tile (Spearman rank
correlation). docs/design.md wants ``dp_sign * s`` to grow with depth, so the sign is that of the
correlation between s and a map that grows with depth. |rho| says how sure it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class TileShifts:
    """Per-tile measurements along one axis: shift (px), best and zero-shift correlation, centres (y, x)."""

    shift_px: np.ndarray  # (T,)
    peak: np.ndarray  # (T,)
    zero: np.ndarray  # (T,)
    centre_yx: np.ndarray  # (T, 2)
    tile_px: int


def highpass(view: np.ndarray, black: float, sigma_px: float = 3.0) -> np.ndarray:
    """log(1 + signal) minus its Gaussian blur: texture only, (H, W) float32 (shading removed)."""
    x = np.log1p(np.clip(view.astype(np.float32) - black, 0.0, None))
    return x - cv2.GaussianBlur(x, (0, 0), sigma_px)


def tile_size(shape_hw: tuple[int, int]) -> int:
    """Tiles of ~1/16 of the short side, 24..96 px: enough texture, local enough to follow depth."""
    return int(np.clip(min(shape_hw) // 16, 24, 96))


def tile_shifts(left_hp: np.ndarray, right_hp: np.ndarray, axis: str, tile_px: int | None = None,
                max_shift_px: int | None = None) -> TileShifts:
    """NCC of every tile at shifts -M..M along ``axis``; parabolic sub-pixel peak. Inputs (H, W)."""
    h, w = left_hp.shape
    t = tile_px or tile_size((h, w))
    m = max_shift_px or max(3, t // 6)
    out = []
    for y in range(m, h - t - m + 1, t):
        for x in range(m, w - t - m + 1, t):
            a = left_hp[y:y + t, x:x + t]
            a = (a - a.mean()) / (a.std() + 1e-6)
            cs = np.empty(2 * m + 1)
            for k, s in enumerate(range(-m, m + 1)):
                dy, dx = (s, 0) if axis == "y" else (0, s)
                b = right_hp[y + dy:y + dy + t, x + dx:x + dx + t]
                cs[k] = float((a * (b - b.mean())).mean() / (b.std() + 1e-6))
            k = int(cs.argmax())
            sub = 0.0
            if 0 < k < 2 * m:
                den = cs[k - 1] - 2 * cs[k] + cs[k + 1]
                sub = 0.5 * (cs[k - 1] - cs[k + 1]) / den if den < 0 else 0.0
            out.append((k - m + sub, cs[k], cs[m], y + t / 2 - 0.5, x + t / 2 - 0.5))
    arr = np.array(out, np.float64).reshape(-1, 5)
    return TileShifts(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3:5], t)


def axis_evidence(left: np.ndarray, right: np.ndarray, black: float) -> dict[str, float]:
    """Median |sub-pixel shift| and median NCC gain along x and along y; views (H, W) raw.

    The axis is the one with the larger median |shift| over tiles with a clear peak (NCC > 0.5):
    sub-pixel, so it also works where the DP disparity stays below a pixel; ``ratio`` is the
    larger over the smaller (+ 0.01 px, the noise floor of the sub-pixel fit).
    """
    lh, rh = highpass(left, black), highpass(right, black)
    out: dict[str, float] = {}
    for axis in ("x", "y"):
        ts = tile_shifts(lh, rh, axis)
        clear = ts.peak > 0.5
        out[f"gain_{axis}"] = float(np.median(ts.peak - ts.zero)) if ts.peak.size else 0.0
        out[f"shift_{axis}_px"] = float(np.median(np.abs(ts.shift_px[clear]))) if clear.any() else 0.0
        out[f"tiles_{axis}"] = int(clear.sum())
    sx, sy = out["shift_x_px"] + 0.01, out["shift_y_px"] + 0.01
    out["axis"] = "x" if sx >= sy else "y"
    out["ratio"] = float(max(sx, sy) / min(sx, sy))
    return out


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    if x.size < 3:
        return 0.0
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    c = np.corrcoef(rx, ry)[0, 1]
    return float(c) if np.isfinite(c) else 0.0


def sign_evidence(left: np.ndarray, right: np.ndarray, black: float, axis: str, grows_with_depth: np.ndarray,
                  valid: np.ndarray) -> dict[str, float]:
    """Spearman rho between tile shifts along ``axis`` and a depth-increasing map on the views' grid.

    Only tiles with a clear correlation peak (> 0.5) inside the search range and with ground
    truth on >= 90 % of their pixels count; their truth is the tile's median.
    """
    ts = tile_shifts(highpass(left, black), highpass(right, black), axis)
    t = ts.tile_px
    m = max(3, t // 6)
    xs, ys = [], []
    for s, pk, (cy, cx) in zip(ts.shift_px, ts.peak, ts.centre_yx):
        y0, x0 = int(round(cy - t / 2 + 0.5)), int(round(cx - t / 2 + 0.5))
        v = valid[y0:y0 + t, x0:x0 + t]
        if pk < 0.5 or abs(s) >= m - 0.5 or v.mean() < 0.9:
            continue
        xs.append(s)
        ys.append(float(np.median(grows_with_depth[y0:y0 + t, x0:x0 + t][v])))
    rho = _spearman(np.array(xs), np.array(ys))
    return {"rho": rho, "tiles": len(xs), "sign": 1 if rho >= 0 else -1}
