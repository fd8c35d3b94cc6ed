"""``dcdp import dp-folder``: a folder of DP views + a depth-like ground truth -> one ``dpd`` shard.

Layout (the Google Pixel 4 DP data of Xin et al. 2021 reads as is)::

    SRC/NNN_left.png  SRC/NNN_right.png       DP views (16-bit, or 8-bit), one channel
    SRC/<gt_dir>/NNN<gt_suffix>.png           ground truth (default gt_defocus_map/NNN_gt.png)
    SRC/<confidence_dir>/NNN<gt_suffix>.png   optional confidence, 0..max -> [0, 1]

The output grid is the DP views' own (or ``size``); DP views are area-resampled onto it, the
ground truth nearest-resampled (values never blend; 0 = no truth stays 0). ``mask`` = GT > 0
(and confidence > 0). ``inv_depth`` holds a map that grows with inverse depth (affine in it
for defocus maps): ``gt_kind="defocus"`` (signed blur, grows with depth) is flipped as
(max + 1 - v) / (max + 1); ``"inv-depth"`` is v / max. The intrinsics are unknown: ``K`` is
all zeros and ``K_known`` is false.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import DcdpError
from ..fsutil import atomic_write_json, provenance
from ..imageio import read_image
from ..progress import Say
from .dp_axis import axis_evidence, sign_evidence

PIXEL4_BLACK = 1024
PIXEL4_WHITE = 1024 + 2**14 - 1  # 14-bit data above a black level of 1024
_VIEW = re.compile(r"^(?P<id>.+)_left\.(?P<ext>png|tif|tiff)$", re.IGNORECASE)


class DpFolderError(DcdpError):
    """A source folder that does not follow the importer's layout."""


@dataclass(frozen=True)
class DpFolderOptions:
    black_level: float = PIXEL4_BLACK
    white_level: float = PIXEL4_WHITE
    dp_axis: str = "auto"  # x | y | auto
    dp_sign: int = 0  # +1 | -1 | 0 = auto
    size: tuple[int, int] | None = None  # (w, h) output grid; None = the DP views' own
    gt_dir: str = "gt_defocus_map"
    gt_suffix: str = "_gt"
    gt_kind: str = "defocus"  # defocus (grows with depth) | inv-depth (grows with inverse depth)
    confidence_dir: str | None = None


@dataclass(frozen=True)
class SourceScene:
    scene_id: str
    left: Path
    right: Path
    gt: Path
    confidence: Path | None


def find_scenes(src: Path, opts: DpFolderOptions) -> list[SourceScene]:
    """Every ``NNN_left`` with its right view and ground truth; a clear error for a wrong layout."""
    if not src.is_dir():
        raise DpFolderError(f"{src}: no such folder of DP views.")
    lefts = sorted(p for p in src.iterdir() if _VIEW.match(p.name))
    if not lefts:
        raise DpFolderError(f"{src}: no DP views named NNN_left.png (and NNN_right.png) in this folder.")
    gt_dir = src / opts.gt_dir
    if not gt_dir.is_dir():
        raise DpFolderError(f"{src}: no ground-truth folder '{opts.gt_dir}' (name it with --gt-dir).")
    scenes = []
    for left in lefts:
        m = _VIEW.match(left.name)
        sid, ext = m["id"], m["ext"]
        right = src / f"{sid}_right.{ext}"
        if not right.is_file():
            raise DpFolderError(f"{left}: its right view {right.name} is missing.")
        gts = sorted(gt_dir.glob(f"{sid}{opts.gt_suffix}.*"))
        if not gts:
            raise DpFolderError(f"{left}: no ground truth {opts.gt_dir}/{sid}{opts.gt_suffix}.png for it.")
        conf = None
        if opts.confidence_dir:
            confs = sorted((src / opts.confidence_dir).glob(f"{sid}{opts.gt_suffix}.*"))
            if not confs:
                raise DpFolderError(f"{left}: no confidence {opts.confidence_dir}/{sid}{opts.gt_suffix}.png for it.")
            conf = confs[0]
        scenes.append(SourceScene(sid, left, right, gts[0], conf))
    return scenes


def _read_view(path: Path) -> np.ndarray:
    img = read_image(path)
    if img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        raise DpFolderError(f"{path}: a DP view must be one 8- or 16-bit channel (got {img.dtype}, shape {img.shape}).")
    return img.astype(np.uint16)


def _unit(img: np.ndarray, path: Path) -> np.ndarray:
    """GT or confidence as float32 in [0, 1] (integer images by their dtype's maximum)."""
    if img.ndim != 2:
        raise DpFolderError(f"{path}: a ground-truth or confidence map must have one channel (got shape {img.shape}).")
    if np.issubdtype(img.dtype, np.integer):
        return img.astype(np.float32) / np.iinfo(img.dtype).max
    return img.astype(np.float32)


def gt_to_inv_depth(gt: np.ndarray, path: Path, gt_kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(inv_depth, valid) from a GT image; 0 marks no truth. See the module docstring."""
    valid = gt > 0
    if gt_kind == "inv-depth":
        inv = _unit(gt, path)
    elif np.issubdtype(gt.dtype, np.integer):
        top = float(np.iinfo(gt.dtype).max) + 1.0
        inv = (top - gt.astype(np.float32)) / top
    else:
        g = gt.astype(np.float32)
        top = float(g[valid].max()) * (1 + 1 / 256) if valid.any() else 1.0
        inv = top - g
    return np.where(valid, inv, 0.0).astype(np.float32), valid


def _resize(img: np.ndarray, size_wh: tuple[int, int], nearest: bool = False) -> np.ndarray:
    if (img.shape[1], img.shape[0]) == tuple(size_wh):
        return img
    down = size_wh[0] < img.shape[1]
    flag = cv2.INTER_NEAREST if nearest else (cv2.INTER_AREA if down else cv2.INTER_LINEAR)
    return cv2.resize(img, tuple(size_wh), interpolation=flag)


def detect_axis_sign(scenes: list[SourceScene], opts: DpFolderOptions, say: Say) -> dict[str, Any]:
    """The folder's DP axis and sign (given or measured); per-scene evidence for the record."""
    per_scene: dict[str, dict[str, Any]] = {}
    views = {}
    for s in scenes:
        views[s.scene_id] = (_read_view(s.left), _read_view(s.right))
    axis = opts.dp_axis
    if axis == "auto":
        votes = 0.0
        for sid, (left, right) in views.items():
            ev = axis_evidence(left, right, opts.black_level)
            per_scene.setdefault(sid, {})["axis"] = ev
            votes += np.log((ev["shift_x_px"] + 0.01) / (ev["shift_y_px"] + 0.01))
            say(f"  {sid}: median |shift| along x {ev['shift_x_px']:.3f} px, along y {ev['shift_y_px']:.3f} px "
                f"(NCC gain {ev['gain_x']:.4f} / {ev['gain_y']:.4f}) -> {ev['axis']}")
        axis = "x" if votes >= 0 else "y"
    sign = opts.dp_sign
    if sign == 0:
        weighted, tiles = 0.0, 0
        for s in scenes:
            left, right = views[s.scene_id]
            raw = read_image(s.gt)
            inv, valid = gt_to_inv_depth(raw, s.gt, opts.gt_kind)
            wh = (left.shape[1], left.shape[0])
            inv, valid = _resize(inv, wh, nearest=True), _resize(valid.astype(np.uint8), wh, nearest=True) > 0
            ev = sign_evidence(left, right, opts.black_level, axis, -inv, valid)  # -inv_depth grows with depth
            per_scene.setdefault(s.scene_id, {})["sign"] = ev
            weighted += ev["rho"] * ev["tiles"]
            tiles += ev["tiles"]
            say(f"  {s.scene_id}: shift along {axis} vs depth: Spearman {ev['rho']:+.3f} over {ev['tiles']} tiles")
        sign = 1 if weighted >= 0 else -1
        per_scene["_sign_rho_weighted"] = weighted / max(tiles, 1)
    return {"dp_axis": axis, "dp_sign": int(sign), "evidence": per_scene}


def import_dp_folder(src: Path, out_dir: Path, opts: DpFolderOptions, name: str | None = None, force: bool = False,
                     progress: Say | None = None) -> dict[str, Any]:
    """Write ``out_dir/<name>.h5`` (kind dpd) and ``<name>.import.json``; returns the summary."""
    from ..shards import ShardWriter, verify_shard

    say = progress or (lambda _m: None)
    if opts.white_level <= opts.black_level:
        raise DpFolderError(f"white level {opts.white_level} must be above the black level {opts.black_level}.")
    if opts.gt_kind not in ("defocus", "inv-depth"):
        raise DpFolderError(f"ground-truth kind '{opts.gt_kind}' is not known (use defocus or inv-depth).")
    src = Path(src)
    scenes = find_scenes(src, opts)
    name = name or src.resolve().name
    out = Path(out_dir) / f"{name}.h5"
    summary_path = Path(out_dir) / f"{name}.import.json"
    record = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()}
    if out.is_file() and not force:
        if not verify_shard(out) and summary_path.is_file():
            old = json.loads(summary_path.read_text())
            if old.get("options") == record:
                say(f"{out}: already imported with these options (--force redoes it)")
                return {**old, "skipped": True}
        raise DpFolderError(f"{out} exists from another import; use --force to replace it, or another --out.")
    say(f"import dp-folder: {len(scenes)} scenes from {src}")
    found = detect_axis_sign(scenes, opts, say)
    first = _read_view(scenes[0].left)
    size_wh = tuple(opts.size) if opts.size else (first.shape[1], first.shape[0])
    attrs = {"source": f"dp-folder:{src.resolve()}", "session": name, "K": np.zeros((3, 3)), "K_known": False,
             "dp_axis": found["dp_axis"], "dp_sign": found["dp_sign"], "dp_black_level": float(opts.black_level),
             "dp_white_level": float(opts.white_level), "gt_kind": opts.gt_kind,
             "dp_axis_method": "given" if opts.dp_axis != "auto" else "auto",
             "dp_sign_method": "given" if opts.dp_sign != 0 else "auto",
             "provenance": provenance(), "import_options": json.dumps(record)}
    optional = ("confidence",) if opts.confidence_dir else ()
    per = []
    with ShardWriter(out, "dpd", (size_wh[1], size_wh[0]), attrs, optional=optional) as writer:
        for s in scenes:
            left, right = _read_view(s.left), _read_view(s.right)
            if left.shape != right.shape:
                raise DpFolderError(f"{s.right}: {right.shape[1]}x{right.shape[0]}, but its left view is {left.shape[1]}x{left.shape[0]}.")
            raw = read_image(s.gt)
            inv, valid = gt_to_inv_depth(raw, s.gt, opts.gt_kind)
            sample = {"dp_left": _resize(left, size_wh), "dp_right": _resize(right, size_wh),
                      "inv_depth": _resize(inv, size_wh, nearest=True)}
            mask = _resize(valid.astype(np.uint8), size_wh, nearest=True)
            if s.confidence is not None:
                conf = _resize(_unit(read_image(s.confidence), s.confidence), size_wh, nearest=True)
                sample["confidence"] = conf.astype(np.float16)
                mask = mask & (conf > 0)
            sample["mask"] = mask.astype(np.uint8)
            meta = {"files": {k: str(getattr(s, k)) for k in ("left", "right", "gt", "confidence") if getattr(s, k)},
                    "dp_size": [left.shape[1], left.shape[0]], "gt_size": [raw.shape[1], raw.shape[0]],
                    "evidence": found["evidence"].get(s.scene_id, {})}
            writer.add(sample, s.scene_id, meta)
            per.append({"scene": s.scene_id, "valid_fraction": float(sample["mask"].mean())})
            say(f"  {s.scene_id}: {size_wh[0]}x{size_wh[1]}, {100 * per[-1]['valid_fraction']:.1f} % with truth")
    summary = {"shard": str(out), "scenes": per, "size": list(size_wh), "dp_axis": found["dp_axis"],
               "dp_sign": found["dp_sign"], "evidence": found["evidence"], "options": record, "skipped": False}
    atomic_write_json(summary_path, summary)
    return summary
