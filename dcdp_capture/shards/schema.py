"""The shard schema: which datasets a kind holds, their dtypes, and the file attributes.

| dataset | dtype | shape | meaning |
|---|---|---|---|
| rgb | uint8 | (N, H, W, 3) | left RGB, original (unrectified) plane, cropped |
| dp_left, dp_right | uint16 | (N, H, W) | DP views, same plane and crop |
| disparity | float32 | (N, H, W) | rectified stereo disparity, full-res px (optional) |
| inv_depth | float32 | (N, H, W) | 1/Z in 1/m, Z along the original left axis; 0 where unknown |
| mask | uint8 | (N, H, W) | 1 = valid ground truth |
| confidence | float16 | (N, H, W) | optional, in [0, 1] |
| pair_id | string | (N,) | NNNN of the source pair (or the source's own id) |
| meta | string | (N,) | per-sample JSON |

Kinds: ``rgbdpd`` (built sessions, Google DP), ``rgbd`` (RGB-D folders, NYUv2), ``dpd`` (DP folders).
Imported ``inv_depth`` may be affine in 1/Z rather than 1/Z itself where the source defines it so
(Pixel 4 defocus maps, Google DP's 8-bit depth; docs/import.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DcdpError

SCHEMA_VERSION = 2  # 2: per-chunk Fletcher-32 on every dataset and a SHA-256 per dataset (attribute "sha256")
READABLE_VERSIONS = (1, 2)  # schema 1 shards read as before, without checksums


class ShardError(DcdpError):
    """A shard that does not follow the schema, or a sample that does not fit it."""


@dataclass(frozen=True)
class ArraySpec:
    dtype: np.dtype
    channels: int | None  # None: (N, H, W); 3: (N, H, W, 3)


ARRAYS: dict[str, ArraySpec] = {
    "rgb": ArraySpec(np.dtype(np.uint8), 3),
    "dp_left": ArraySpec(np.dtype(np.uint16), None),
    "dp_right": ArraySpec(np.dtype(np.uint16), None),
    "disparity": ArraySpec(np.dtype(np.float32), None),
    "inv_depth": ArraySpec(np.dtype(np.float32), None),
    "mask": ArraySpec(np.dtype(np.uint8), None),
    "confidence": ArraySpec(np.dtype(np.float16), None),
}

_GT = ("inv_depth", "mask")
KINDS: dict[str, tuple[str, ...]] = {
    "rgbdpd": ("rgb", "dp_left", "dp_right", *_GT),
    "rgbd": ("rgb", *_GT),
    "dpd": ("dp_left", "dp_right", *_GT),
}
OPTIONAL = ("disparity", "confidence")

COMMON_ATTRS = ("schema_version", "kind", "source", "K", "provenance")
DP_ATTRS = ("dp_axis", "dp_sign", "dp_black_level", "dp_white_level")
BUILT_ATTRS = ("calibration_sha256", "baseline_mm", "f_rect_px", "crop_px", "backproject", "stereo_model")


def required_attrs(kind: str) -> tuple[str, ...]:
    return COMMON_ATTRS + (DP_ATTRS if "dp_left" in KINDS[kind] else ())


def check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ShardError(f"unknown shard kind '{kind}' (known: {', '.join(KINDS)}).")


def check_sample(sample: dict[str, np.ndarray], kind: str, size_hw: tuple[int, int]) -> None:
    """A sample must hold the kind's arrays (plus optional ones) at the shard's size and dtype."""
    missing = [name for name in KINDS[kind] if name not in sample]
    if missing:
        raise ShardError(f"a '{kind}' sample needs {', '.join(missing)}.")
    h, w = size_hw
    for name, array in sample.items():
        if name not in ARRAYS:
            raise ShardError(f"'{name}' is not a shard dataset (known: {', '.join(ARRAYS)}).")
        spec = ARRAYS[name]
        shape = (h, w) if spec.channels is None else (h, w, spec.channels)
        if array.shape != shape:
            raise ShardError(f"sample array '{name}' has shape {array.shape}; this shard needs {shape}.")
        if array.dtype != spec.dtype:
            raise ShardError(f"sample array '{name}' is {array.dtype}; the schema says {spec.dtype}.")
