"""A pure "DP shift -> inverse depth" toy: the one depth cue is the left/right displacement.

The left view is a random smooth texture; the right view is the same texture warped along the
DP axis by d = gain · (2·inv − 1) px (bilinear); the inverse depth is a smooth field plus two
rectangles (no ties, so 1-SRCC is meaningful). The texture is independent of depth, so only the
shift predicts it. Used by tests/difuse/test_dp_cue.py and tools/probe_dp_cue.py to show that a
DP network learns the cue (docs/train.md, "Why the DP cue was not learned"), in memory or as the
16-bit DP shards `dcdp train` reads (write_toy_shard, held_out_score).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..difuse.metrics import dp_metrics


def dp_shift_batch(gen: torch.Generator, b: int, size: int, axis: str = "x", gain_px: float = 2.0, shift: bool = True,
                   rect_px: tuple[int, int] = (8, 18), margin_px: int = 10):
    """(dp_left, dp_right, inv_depth), each (b, 1, size, size); right(p) = left(p + d(p) along ``axis``).

    ``shift=False`` gives views without the displacement (the control that must stay near chance);
    the rectangles are ``rect_px`` = [min, max) px on a side, their corners ``margin_px`` from the far edges.
    """
    h = w = size
    tex = F.interpolate(torch.randn(b, 1, h // 2, w // 2, generator=gen), size=(h, w), mode="bicubic", align_corners=False)
    tex = (tex - tex.mean()) / tex.std() * 0.15 + 0.5
    low = F.interpolate(torch.rand(b, 1, 3, 3, generator=gen), size=(h, w), mode="bicubic", align_corners=True)
    inv = (0.15 + 0.3 * low).clamp(0.0, 1.0)
    for i in range(b):
        for _ in range(2):
            y0, x0 = torch.randint(0, h - margin_px, (2,), generator=gen).tolist()
            hh, ww = torch.randint(rect_px[0], rect_px[1], (2,), generator=gen).tolist()
            level = 0.5 + 0.4 * torch.rand(1, generator=gen)
            inv[i, :, y0:y0 + hh, x0:x0 + ww] = level + 0.1 * low[i, :, y0:y0 + hh, x0:x0 + ww]
    d = gain_px * (2.0 * inv[:, 0] - 1.0) if shift else torch.zeros_like(inv[:, 0])
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    if axis == "x":
        gx, gy = (xs + d) / (w - 1) * 2 - 1, (ys / (h - 1) * 2 - 1).expand_as(d)
    else:
        gx, gy = (xs / (w - 1) * 2 - 1).expand_as(d), (ys + d) / (h - 1) * 2 - 1
    right = F.grid_sample(tex, torch.stack([gx, gy], -1), mode="bilinear", padding_mode="border", align_corners=True)
    return tex.clamp(0, 1), right.clamp(0, 1), inv


def mean_one_minus_srcc(model: torch.nn.Module, batches) -> float:
    """Mean 1-SRCC of a DP model ``model(None, dp_left, dp_right)[0]`` over (left, right, inv) batches."""
    model.eval()
    out = []
    with torch.no_grad():
        for left, right, inv in batches:
            pred = model(None, left, right)[0]
            for i in range(inv.shape[0]):
                conf = np.ones(inv.shape[-2:], np.float32)
                out.append(dp_metrics(pred[i, 0].numpy(), inv[i, 0].numpy(), conf)["one_minus_srcc"])
    model.train()
    return float(np.mean(out))


def write_toy_shard(path: Path, count: int, seed: int, gain: float, size_wh=(128, 96), axis: str = "y") -> Path:
    """``count`` toy samples along ``axis`` as a dpd shard (16-bit views, black level 0), mask everywhere."""
    from ..shards import ShardWriter

    w, h = size_wh
    attrs = {"source": "toy", "K": np.eye(3), "provenance": {"command": "dcdp_capture.testing.dp_toy"}, "dp_axis": axis,
             "dp_sign": 1, "dp_black_level": 0, "dp_white_level": 65535, "session": path.stem}
    gen = torch.Generator().manual_seed(seed)
    with ShardWriter(path, "dpd", (h, w), attrs) as writer:
        for i in range(count):
            left, right, inv = dp_shift_batch(gen, 1, max(w, h), axis, gain, rect_px=(16, 48), margin_px=24)
            u16 = lambda t: (t[0, 0, :h, :w].numpy() * 65535).round().astype(np.uint16)  # noqa: E731
            writer.add({"dp_left": u16(left), "dp_right": u16(right), "inv_depth": inv[0, 0, :h, :w].numpy(),
                        "mask": np.ones((h, w), np.uint8)}, f"{i + 1:04d}")
    return path


def held_out_score(model: torch.nn.Module, shard: Path, same_views: bool = False) -> float:
    """Mean 1-SRCC over the whole samples of ``shard`` (dcdp eval's metric), optionally with dp_right := dp_left."""
    from ..shards.dataset import ShardDataset

    data = ShardDataset([shard], crop_hw=None, flip=False)
    out = []
    model.eval()
    with torch.no_grad():
        for k in range(len(data)):
            item = data[k]
            left, right = item["dp_left"][None], item["dp_right"][None]
            pred = model(None, left, left if same_views else right)[0][0, 0].numpy()
            out.append(dp_metrics(pred, item["inv_depth"][0].numpy(), item["mask"][0].float().numpy())["one_minus_srcc"])
    return float(np.mean(out))
