"""A torch Dataset over shards: lazy per-worker file handles, random crops, DP-aware flips.

A flip along the DP disparity axis mirrors the DP views' relative shift, so it also swaps
``dp_left`` and ``dp_right``; that keeps ``dp_sign · shift`` growing with depth (docs/design.md).
A flip across the other axis leaves the views as they are.

``drop_dp=True`` serves any shard with RGB (``rgbdpd`` or ``rgbd``) as an ``rgbd`` one: the DP views
are neither decoded nor returned, and the two kinds may be mixed (the RGB-only stage trains on
NYUv2 / RGB-D folders and on dcdp sessions' RGB + depth together, with no copy of the data).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from .reader import ShardReader
from .schema import ShardError

TRAINING_ARRAYS = ("rgb", "dp_left", "dp_right", "inv_depth", "mask", "confidence")
DP_ARRAYS = ("dp_left", "dp_right")


class ShardDataset(Dataset):
    """Samples of one or more shards, as float tensors.

    Each item is a dict: ``rgb`` (3, h, w) in [0, 1], ``dp_left``/``dp_right`` (1, h, w) normalised
    by the black/white level to [0, 1], ``inv_depth`` (1, h, w), ``mask`` (1, h, w) bool, plus
    ``confidence`` (1, h, w) when every shard given has it. ``crop_hw`` = (h, w) random crops (None: whole samples);
    ``flip`` enables random flips along both axes. Files are opened in the worker that reads them.
    ``drop_dp``: no DP views (see the module docstring); ``kind`` is then ``rgbd`` for shards with RGB.
    """

    def __init__(self, paths: list[str | Path], crop_hw: tuple[int, int] | None = None, flip: bool = False, seed: int = 0,
                 drop_dp: bool = False):
        self.readers = [ShardReader(p) for p in paths]
        if not self.readers:
            raise ShardError("no shard files given.")
        self.index = [(r, i) for r, reader in enumerate(self.readers) for i in range(len(reader))]
        self.drop_dp = drop_dp
        # without DP every shard with RGB is an rgbd one; a dpd shard stays dpd (and is refused by the RGB model)
        kinds = {"rgbd" if drop_dp and "rgb" in reader.arrays else reader.kind for reader in self.readers}
        if len(kinds) > 1:
            raise ShardError(f"the shards mix kinds ({', '.join(sorted(kinds))}); train on one kind at a time.")
        self.kind = kinds.pop()
        # batches need the same keys in every item: confidence only when every shard has it
        self.with_confidence = all("confidence" in reader.arrays for reader in self.readers)
        for reader in self.readers:
            h, w = reader.size_hw
            if crop_hw and (crop_hw[0] > h or crop_hw[1] > w):
                raise ShardError(f"{reader.path}: samples are {w}x{h}, smaller than the crop {crop_hw[1]}x{crop_hw[0]}.")
        self.crop_hw, self.flip, self.seed = crop_hw, flip, seed
        self.epoch = 0
        for reader in self.readers:
            reader.close()  # handed to workers unopened

    def __len__(self) -> int:
        return len(self.index)

    def set_epoch(self, epoch: int) -> None:
        """Different crops and flips each epoch, reproducible from (seed, epoch, index)."""
        self.epoch = epoch

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        r, i = self.index[item]
        reader = self.readers[r]
        rng = np.random.default_rng((self.seed, self.epoch, item))
        h, w = reader.size_hw
        window = None
        if self.crop_hw:
            ch, cw = self.crop_hw
            window = (int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1)), ch, cw)
        # only what training uses: decompressing the stereo disparity too would cost a quarter more
        skip = (DP_ARRAYS if self.drop_dp else ()) + (() if self.with_confidence else ("confidence",))
        wanted = tuple(n for n in TRAINING_ARRAYS if n in reader.arrays and n not in skip)
        arrays = reader.read(i, names=wanted, window=window)
        attrs = reader.attrs
        out: dict[str, torch.Tensor] = {}
        if "rgb" in arrays:
            out["rgb"] = torch.from_numpy(arrays["rgb"]).permute(2, 0, 1).float() / 255.0
        if "dp_left" in arrays:
            black, white = float(attrs["dp_black_level"]), float(attrs["dp_white_level"])
            for side in ("dp_left", "dp_right"):
                dp = (arrays[side].astype(np.float32) - black) / (white - black)
                out[side] = torch.from_numpy(np.clip(dp, 0.0, None))[None]
        out["inv_depth"] = torch.from_numpy(arrays["inv_depth"])[None]
        out["mask"] = torch.from_numpy(arrays["mask"] > 0)[None]
        if "confidence" in arrays:
            out["confidence"] = torch.from_numpy(arrays["confidence"].astype(np.float32))[None]
        if self.flip:
            dp_axis = attrs.get("dp_axis", "y")
            for axis_name, dim in (("y", -2), ("x", -1)):
                if rng.random() < 0.5:
                    out = {k: v.flip(dim) for k, v in out.items()}
                    if axis_name == dp_axis and "dp_left" in out:
                        out["dp_left"], out["dp_right"] = out["dp_right"], out["dp_left"]
        return out
