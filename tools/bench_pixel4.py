"""Sim-to-real: a DP-only model trained on simulated shards, evaluated on the real Pixel 4 scenes.

1. ``dcdp import dp-folder`` of ../shared/data/pixel4_dp at 1344x1008 (the ground truth's own
   size: the truth is never resampled, the DP views are area-resampled from 2016x1512);
2. ``train`` the ``dp`` variant on simulated rgbdpd shards (`dcdp simulate-shards`, DP axis
   and sign as found on the Pixel 4 views) unless ``--checkpoint`` is given;
3. ``evaluate`` it on the imported shard (whole 1344x1008 samples, mask = GT > 0), and on a copy
   with dp_right := dp_left (the DP shift removed: does the model use it on real data?);
4. a trivial baseline on the same scenes: the raw DP shift along the DP axis, measured by
   dense normalised cross-correlation of the high-passed views (window 31 px, parabolic
   sub-pixel peak), scored with the same metrics (they are affine- and sign-invariant); the
   image row (a layout prior with no DP); and the untrained dp network (same seed).

``--input-scale S [S ...]``: every row at each scale: the network (and the raw-shift baseline) runs on
the views area-resampled by S and its output is resized back to 1344x1008, where it is scored
(``dcdp eval --input-scale``; docs/train.md says which scale and why).

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_pixel4.py --sim /tmp/dcdp_bench/sim_dp_train.h5 \
        --out /tmp/dcdp_bench/pixel4 --epochs 20 --lam 0
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from dcdp_capture.difuse.evaluation import evaluate
from dcdp_capture.difuse.metrics import dp_metrics, mean_metrics
from dcdp_capture.difuse.trainer import TrainConfig, train
from dcdp_capture.fsutil import provenance
from dcdp_capture.importers import DpFolderOptions, import_dp_folder
from dcdp_capture.importers.dp_axis import highpass
from dcdp_capture.shards import ShardReader

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "pixel4_dp"


def dense_shift(left: np.ndarray, right: np.ndarray, black: float, axis: str, max_shift: int = 8, win: int = 31) -> np.ndarray:
    """Per-pixel shift of ``right`` vs ``left`` along ``axis`` (px), NCC over a win x win window. (H, W)."""
    lh, rh = highpass(left, black), highpass(right, black)
    if axis == "y":
        lh, rh = lh.T.copy(), rh.T.copy()
    box = lambda a: cv2.boxFilter(a, -1, (win, win), borderType=cv2.BORDER_REFLECT)  # noqa: E731
    ll = box(lh * lh)
    cs = []
    for s in range(-max_shift, max_shift + 1):
        rs = np.roll(rh, -s, axis=1)  # rs(p) = right(p + s)
        cs.append(box(lh * rs) / np.sqrt(ll * box(rs * rs) + 1e-9))
    cs = np.stack(cs)
    k = np.clip(cs.argmax(0), 1, 2 * max_shift - 1)
    c0, c1, c2 = (np.take_along_axis(cs, (k + d)[None], 0)[0] for d in (-1, 0, 1))
    den = c0 - 2 * c1 + c2
    sub = np.where(den < 0, 0.5 * (c0 - c2) / np.where(den < 0, den, -1), 0.0)
    shift = (k - max_shift + sub).astype(np.float32)
    return shift.T if axis == "y" else shift


def _row(s: dict, a: dict, scale: float = 1.0) -> np.ndarray:
    """Image row index: 'nearer towards the bottom', a scene-layout prior with no DP at all (at any scale)."""
    h, w = s["inv_depth"].shape
    return np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)


def _shift(s: dict, a: dict, scale: float = 1.0) -> np.ndarray:
    h, w = s["dp_left"].shape
    views = [s[k].astype(np.float32) for k in ("dp_left", "dp_right")]
    if scale != 1:
        views = [cv2.resize(v, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA) for v in views]
    shift = -int(a["dp_sign"]) * dense_shift(*views, float(a["dp_black_level"]), a["dp_axis"])
    return shift if scale == 1 else cv2.resize(shift, (w, h), interpolation=cv2.INTER_LINEAR)


def baselines(shard: Path, scale: float = 1.0) -> list[dict]:
    """Trivial predictors scored like the models: the raw DP shift (measured at ``scale``), and the row position."""
    out = []
    for name, fn in (("baseline: raw DP shift (dense NCC)", _shift), ("baseline: image row (no DP)", _row)):
        per = []
        with ShardReader(shard) as r:
            for i in range(len(r)):
                s = r.read(i)
                per.append(dp_metrics(fn(s, r.attrs, scale), s["inv_depth"], s["mask"].astype(np.float32)))
        out.append({"model": name, "samples": len(per), "metrics": mean_metrics(per), "per_sample": per, "input_scale": scale})
    return out


def equal_views_shard(src: Path, dst: Path) -> Path:
    """A copy of ``src`` with dp_right := dp_left: the DP shift removed, the DP image content kept."""
    from dcdp_capture.shards import ShardWriter
    from dcdp_capture.shards.schema import OPTIONAL

    if dst.is_file():  # written atomically, so a file there is complete
        return dst
    with ShardReader(src) as r:
        attrs = {k: v for k, v in r.attrs.items() if k not in ("schema_version", "kind")}
        optional = tuple(n for n in r.arrays if n in OPTIONAL)
        with ShardWriter(dst, r.kind, r.size_hw, attrs | {"provenance": provenance()}, optional=optional) as w:
            for i in range(len(r)):
                s = r.read(i)
                s["dp_right"] = s["dp_left"].copy()
                w.add(s, r.pair_id(i), r.meta(i))
    return dst


def untrained_checkpoint(path: Path, shard: Path, seed: int) -> Path:
    """The same dp network at its random initialisation (seed), to show what training added."""
    import torch

    from dcdp_capture.difuse.checkpoint import save_checkpoint
    from dcdp_capture.difuse.model import create_model

    with ShardReader(shard) as r:
        axis, sign = r.attrs["dp_axis"], int(r.attrs["dp_sign"])
    torch.manual_seed(seed)
    save_checkpoint(path, create_model("dp", dp_axis=axis, dp_sign=sign), "dp")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim", type=Path, nargs="+", required=True, help="simulated rgbdpd shards for training")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--src", type=Path, default=SHARED)
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lam", type=float, default=30.0, help="weight of the gradient-matching term (paper: 30)")
    ap.add_argument("--lam-delay", type=float, default=TrainConfig.lam_delay,
                    help="fraction of the steps trained with λ = 0 first (default: the trainer's; 0 = the paper; docs/train.md)")
    ap.add_argument("--input-scale", type=float, nargs="+", default=[1.0],
                    help="evaluate with the views resampled by each of these factors (dcdp eval --input-scale)")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    say = lambda m: print(m, file=sys.stderr)  # noqa: E731
    imported = import_dp_folder(a.src, a.out / "shards", DpFolderOptions(size=(1344, 1008)), name="pixel4_dp", progress=say)
    shard = Path(imported["shard"])
    t0 = time.perf_counter()
    ckpt = a.checkpoint
    if ckpt is None:
        cfg = TrainConfig(model="dp", crop_wh=(128, 96), epochs=a.epochs, batch_size=4, lr=a.lr, lam=a.lam,
                          lam_delay=a.lam_delay, seed=a.seed)
        res = train(list(a.sim), a.out / "dp_run", cfg, progress=say)
        ckpt = a.out / "dp_run" / "last.pt"
        say(f"trained in {time.perf_counter() - t0:.0f} s; sim validation {res.last}")
    same = equal_views_shard(shard, a.out / "shards" / "pixel4_dp_equal_views.h5")
    untrained = untrained_checkpoint(a.out / "untrained.pt", shard, a.seed)
    results = []
    for scale in a.input_scale:
        tag = "" if scale == 1 else f"_x{scale:g}"
        rows = [(ckpt, shard, "eval", "dp (sim-trained, final epoch)"),
                (ckpt, same, "eval_equal_views", "the same checkpoint, dp_right := dp_left (DP shift removed)"),
                (untrained, shard, "eval_untrained", "dp at its random initialisation (seed, no training)")]
        for path, data, sub, name in rows:  # as dicts, beside the baselines' rows
            results.append(evaluate(path, [data], a.out / (sub + tag), progress=say, input_scale=scale).as_dict() | {"model": name})
        results += baselines(shard, scale)
    lines = [f"Command: `OMP_NUM_THREADS=1 .venv/bin/python tools/bench_pixel4.py {shlex.join(sys.argv[1:])}`", "",
             f"Pixel 4 import: dp_axis {imported['dp_axis']}, dp_sign {imported['dp_sign']:+d}, grid 1344x1008, mask = GT > 0.", "",
             "| input scale | model | scenes | 1-SRCC | AIWE(1) | AIWE(2) |", "|---|---|---|---|---|---|"]
    for r in results:
        m = r["metrics"]
        lines.append(f"| {r['input_scale']:g} | {r['model']} | {r['samples']} | {m['one_minus_srcc']:.4f} | {m['aiwe1']:.4f} | "
                     f"{m['aiwe2']:.4f} |")
    lines += ["", "Per scene (1-SRCC): " + "; ".join(
        f"x{r['input_scale']:g} {r['model']}: " + ", ".join(f"{p['one_minus_srcc']:.3f}" for p in r["per_sample"]) for r in results)]
    text = "\n".join(lines) + "\n"
    (a.out / "table.md").write_text(text)
    (a.out / "results.json").write_text(json.dumps([{k: r[k] for k in ("model", "input_scale", "samples", "metrics", "per_sample")}
                                                    for r in results], indent=1))
    print(text)


if __name__ == "__main__":
    main()
