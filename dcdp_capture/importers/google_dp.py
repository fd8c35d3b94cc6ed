"""``dcdp import google-dp``: the Google Pixel DP data of Garg et al. (ICCV 2019) -> ``rgbdpd`` shards.

Layout (google-research/google-research ``dual_pixels``: README and ``eval/script.py``; file
names as the public loaders of that data read them)::

    SPLIT/scaled_images/CAPTURE/**/*_VIEW.jpg      RGB
    SPLIT/merged_depth/CAPTURE/**/*_VIEW.png       8-bit depth (the truth); sets the output grid
    SPLIT/merged_conf/CAPTURE/**/*_VIEW.exr|npy    its confidence (the evaluation's weights)
    SPLIT/raw_left_pd/CAPTURE/**/*_VIEW.png        left DP view (one 16-bit channel)
    SPLIT/raw_right_pd/CAPTURE/**/*_VIEW.png       right DP view

SPLIT is ``train`` or ``test``; VIEW one of the five rig phones (``center`` is the one evaluated).
The official evaluation reads ``merged_depth / 255`` as the target, weights it by the confidence,
and crops the centre 512 rows x 384 columns (``CROP_HEIGHT = 512``, ``CROP_WIDTH = 384``; offsets
``(H - 512) // 2``, ``(W - 384) // 2``) of prediction, target and confidence. Its metrics are
affine-invariant in the prediction. We store ``inv_depth = (256 - v) / 255`` (``depth_order =
"far-high"``: 8-bit values that grow with depth, as the data's public loaders convert them with
near 0.2 m / far 100 m) or ``(v + 1) / 255`` (``"near-high"``): the official target times -1 or +1
plus an offset (which keeps it > 0, as shards want inside the mask). The affine fit absorbs both,
so AIWE(1), AIWE(2) and 1-|SRCC| are the official script's. The crop is applied at import (``crop = "official"``, the default for ``test``),
so ``dcdp eval`` on whole samples is the official protocol.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..difuse.protocols import GOOGLE_CROP_HW as OFFICIAL_CROP_HW  # the official evaluation's crop, one definition
from ..fsutil import provenance
from ..imageio import read_image
from .common import ImporterError, Sample, Say, check_aspect, counted, existing_import, read_confidence_file, resize_to, write_shards, write_summary
from .dp_axis import axis_evidence, sign_evidence
from .rgbd_folder import read_rgb

VIEWS = ("center", "top", "bottom", "left", "right")
FOLDERS = ("scaled_images", "merged_depth", "merged_conf", "raw_left_pd", "raw_right_pd")


@dataclass(frozen=True)
class GoogleDpOptions:
    split: str = "test"  # train | test
    view: str = "center"
    crop: str = "auto"  # auto (official for test, none for train) | official | none
    depth_order: str = "far-high"  # far-high: 8-bit value grows with depth | near-high
    black_level: float = 0.0
    white_level: float = 16368.0  # 1023 x 16, the normalisation the data's public loaders use
    dp_axis: str = "auto"
    dp_sign: int = 0  # 0 = auto
    detect_on: int = 8  # captures used to measure an auto axis / sign
    limit: int | None = None
    samples_per_shard: int = 500

    @property
    def effective_crop(self) -> str:
        return ("official" if self.split == "test" else "none") if self.crop == "auto" else self.crop


@dataclass(frozen=True)
class Capture:
    name: str
    files: dict[str, Path]  # FOLDERS -> file


def split_root(src: Path, split: str) -> Path:
    """SRC itself when it holds merged_depth/, else SRC/SPLIT; checks every folder is there."""
    if not src.is_dir():
        raise ImporterError(f"{src}: no such folder.")
    root = src if (src / "merged_depth").is_dir() else src / split
    if not (root / "merged_depth").is_dir():
        raise ImporterError(f"{src}: no merged_depth/ folder here or in {split}/; this is not the Google DP data's layout.")
    for folder in FOLDERS:
        if not (root / folder).is_dir():
            raise ImporterError(f"{root}: the {folder}/ folder is missing (the Google DP layout has {', '.join(FOLDERS)}).")
    return root


def _one(folder: Path, patterns: tuple[str, ...], capture: str) -> Path:
    found = sorted({p for pat in patterns for p in folder.rglob(pat) if p.is_file()})
    if not found:
        raise ImporterError(f"{folder}: no {' or '.join(patterns)} for capture {capture}.")
    if len(found) > 1:
        raise ImporterError(f"{folder}: {len(found)} files match {patterns[0]} for capture {capture}; expected one.")
    return found[0]


def find_captures(root: Path, view: str) -> list[Capture]:
    if view not in VIEWS:
        raise ImporterError(f"view '{view}' is not one of the rig's ({', '.join(VIEWS)}).")
    names = sorted(p.name for p in (root / "merged_depth").iterdir() if p.is_dir())
    if not names:
        raise ImporterError(f"{root / 'merged_depth'}: no capture folders in it.")
    patterns = {"scaled_images": (f"*_{view}.jpg", f"*_{view}.jpeg", f"*_{view}.png"), "merged_depth": (f"*_{view}.png",),
                "merged_conf": (f"*_{view}.exr", f"*_{view}.npy"), "raw_left_pd": (f"*_{view}.png",),
                "raw_right_pd": (f"*_{view}.png",)}
    out = []
    for name in names:
        files = {}
        for folder in FOLDERS:
            where = root / folder / name
            if not where.is_dir():
                raise ImporterError(f"{root / folder}: no folder for capture {name}.")
            files[folder] = _one(where, patterns[folder], name)
        out.append(Capture(name, files))
    return out


def _view(path: Path) -> np.ndarray:
    img = read_image(path)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise ImporterError(f"{path}: a DP view must be one 8- or 16-bit channel (got {img.dtype}, shape {img.shape}).")
    return img


def read_capture(cap: Capture, opts: GoogleDpOptions) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One capture on the merged_depth grid, uncropped: arrays as the shard stores them, and meta."""
    depth_path = cap.files["merged_depth"]
    v = read_image(depth_path)
    if v.ndim != 2 or v.dtype != np.uint8:
        raise ImporterError(f"{depth_path}: merged_depth must be one 8-bit channel (got {v.dtype}, shape {v.shape}).")
    grid_wh = (v.shape[1], v.shape[0])
    rgb = read_rgb(cap.files["scaled_images"])
    left, right = _view(cap.files["raw_left_pd"]), _view(cap.files["raw_right_pd"])
    if left.shape != right.shape:
        raise ImporterError(f"{cap.files['raw_right_pd']}: {right.shape[1]}x{right.shape[0]}, but its left view is {left.shape[1]}x{left.shape[0]}.")
    conf = read_confidence_file(cap.files["merged_conf"])
    for key, shape, what in (("scaled_images", rgb.shape[:2], "image"), ("raw_left_pd", left.shape, "DP view"),
                             ("merged_conf", conf.shape, "confidence map")):
        check_aspect(cap.files[key], shape, grid_wh, what)
    v32 = v.astype(np.float32)  # the official target is v / 255
    conf = resize_to(conf, grid_wh, nearest=True)
    sample = {"rgb": resize_to(rgb, grid_wh), "dp_left": resize_to(left, grid_wh).astype(np.uint16),
              "dp_right": resize_to(right, grid_wh).astype(np.uint16),
              "inv_depth": (((256.0 - v32) if opts.depth_order == "far-high" else (v32 + 1.0)) / 255.0).astype(np.float32),
              "mask": (conf > 0).astype(np.uint8), "confidence": conf.astype(np.float16)}
    meta = {"capture": cap.name, "view": opts.view, "files": {k: str(p) for k, p in cap.files.items()},
            "sizes": {"rgb": [rgb.shape[1], rgb.shape[0]], "dp": [left.shape[1], left.shape[0]], "depth": list(grid_wh)},
            "dp_range": [int(min(left.min(), right.min())), int(max(left.max(), right.max()))]}
    return sample, meta


def centre_crop(sample: dict[str, np.ndarray], path: Path) -> tuple[dict[str, np.ndarray], list[int]]:
    """The official evaluation's centre crop (512 rows x 384 columns) of every array."""
    h, w = sample["inv_depth"].shape
    ch, cw = OFFICIAL_CROP_HW
    if h < ch or w < cw:
        raise ImporterError(f"{path}: {w}x{h} is smaller than the official {cw}x{ch} evaluation crop (use --crop none).")
    y0, x0 = (h - ch) // 2, (w - cw) // 2
    return {k: np.ascontiguousarray(a[y0:y0 + ch, x0:x0 + cw]) for k, a in sample.items()}, [x0, y0, cw, ch]


def detect_axis_sign(caps: list[Capture], opts: GoogleDpOptions, say: Say) -> dict[str, Any]:
    """The DP axis and sign, given or measured on the first ``detect_on`` captures (see dp_axis)."""
    axis, sign, evidence = opts.dp_axis, opts.dp_sign, {}
    if axis != "auto" and sign != 0:
        return {"dp_axis": axis, "dp_sign": sign, "evidence": evidence}
    loaded = [(c.name, read_capture(c, opts)[0]) for c in caps[: max(1, opts.detect_on)]]
    if axis == "auto":
        votes = 0.0
        for name, s in loaded:
            ev = axis_evidence(s["dp_left"], s["dp_right"], opts.black_level)
            evidence.setdefault(name, {})["axis"] = ev
            votes += np.log((ev["shift_x_px"] + 0.01) / (ev["shift_y_px"] + 0.01))
        axis = "x" if votes >= 0 else "y"
        say(f"  DP axis {axis} (measured on {len(loaded)} captures)")
    if sign == 0:
        weighted, tiles = 0.0, 0
        for name, s in loaded:
            ev = sign_evidence(s["dp_left"], s["dp_right"], opts.black_level, axis, -s["inv_depth"], s["mask"] > 0)
            evidence.setdefault(name, {})["sign"] = ev
            weighted, tiles = weighted + ev["rho"] * ev["tiles"], tiles + ev["tiles"]
        sign = 1 if weighted >= 0 else -1
        evidence["_sign_rho_weighted"] = weighted / max(tiles, 1)
        say(f"  DP sign {sign:+d} (tile-weighted Spearman {evidence['_sign_rho_weighted']:+.3f} over {tiles} tiles)")
    return {"dp_axis": axis, "dp_sign": int(sign), "evidence": evidence}


def _samples(caps: list[Capture], opts: GoogleDpOptions, size_hw: tuple[int, int], stats: dict[str, Any]) -> Iterator[Sample]:
    for cap in caps:
        sample, meta = read_capture(cap, opts)
        if opts.effective_crop == "official":
            sample, meta["crop_px"] = centre_crop(sample, cap.files["merged_depth"])
        if sample["inv_depth"].shape != tuple(size_hw):
            h, w = sample["inv_depth"].shape
            raise ImporterError(f"{cap.files['merged_depth']}: {w}x{h}, but the first capture's grid is {size_hw[1]}x{size_hw[0]} "
                                "(one shard holds one size; use --crop official).")
        lo, hi = meta["dp_range"]
        stats["dp_min_seen"], stats["dp_max_seen"] = min(stats.get("dp_min_seen", lo), lo), max(stats.get("dp_max_seen", hi), hi)
        yield sample, cap.name, meta


def import_google_dp(src: Path, out_dir: Path, opts: GoogleDpOptions, name: str | None = None, force: bool = False,
                     progress: Say | None = None) -> dict[str, Any]:
    """Write ``out_dir/NAME-NNN.h5`` (kind rgbdpd) and ``NAME.import.json``; returns the summary."""
    say = progress or (lambda _m: None)
    for value, allowed, what in ((opts.split, ("train", "test"), "split"), (opts.crop, ("auto", "official", "none"), "crop"),
                                 (opts.depth_order, ("far-high", "near-high"), "depth order"),
                                 (opts.dp_axis, ("x", "y", "auto"), "DP axis")):
        if value not in allowed:
            raise ImporterError(f"{what} '{value}' is not known (use {', '.join(allowed)}).")
    if opts.dp_sign not in (-1, 0, 1):
        raise ImporterError(f"DP sign {opts.dp_sign} is not known (use 1, -1, or 0 to measure it).")
    if opts.white_level <= opts.black_level:
        raise ImporterError(f"white level {opts.white_level} must be above the black level {opts.black_level}.")
    root = split_root(Path(src), opts.split)
    caps = find_captures(root, opts.view)[: opts.limit] if opts.limit else find_captures(root, opts.view)
    name = name or f"google-dp-{opts.split}-{opts.view}"
    record = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()}
    old = existing_import(out_dir, name, record, force, say)
    if old is not None:
        return old
    say(f"import google-dp: {len(caps)} captures ({opts.split}, {opts.view}) from {root}, crop {opts.effective_crop}")
    found = detect_axis_sign(caps, opts, say)
    size_hw = OFFICIAL_CROP_HW if opts.effective_crop == "official" else read_image(caps[0].files["merged_depth"]).shape[:2]
    attrs = {"source": f"google-dp:{root.resolve()}", "session": name, "K": np.zeros((3, 3)), "K_known": False,
             "dp_axis": found["dp_axis"], "dp_sign": found["dp_sign"], "dp_black_level": float(opts.black_level),
             "dp_white_level": float(opts.white_level), "gt_kind": f"google-merged-depth-{opts.depth_order}",
             "eval_crop": opts.effective_crop, "split": opts.split, "view": opts.view,
             "dp_axis_method": "given" if opts.dp_axis != "auto" else "auto",
             "dp_sign_method": "given" if opts.dp_sign != 0 else "auto",
             "provenance": provenance(), "import_options": json.dumps(record)}
    stats: dict[str, Any] = {}
    shards = write_shards(out_dir, name, "rgbdpd", size_hw, attrs, counted(_samples(caps, opts, size_hw, stats), len(caps), say, every=25),
                          opts.samples_per_shard, ("confidence",), say)
    if stats["dp_max_seen"] > opts.white_level:
        say(f"  warning: DP values reach {stats['dp_max_seen']}, above the white level {opts.white_level:g}; "
            "pass the data's --white-level (and --force)")
    summary = {"shards": [str(p) for p in shards], "kind": "rgbdpd", "samples": len(caps), "size": [size_hw[1], size_hw[0]],
               "split": opts.split, "view": opts.view, "crop": opts.effective_crop, "dp_axis": found["dp_axis"],
               "dp_sign": found["dp_sign"], "evidence": found["evidence"], **stats, "options": record, "skipped": False}
    return write_summary(out_dir, name, summary)
