#!/usr/bin/env python3
"""Stereo benchmark: SGBM+WLS and network checkpoints side by side, with and without a
vertical misalignment of the right view, plus seconds per megapixel and a 2000x1500 run.

Data
  motorcycle  Middlebury 2014 "Motorcycle" as shipped by scikit-image (skimage.data.
              stereo_motorcycle(): 741x500, a quarter of the full resolution, disparity in
              quarter-resolution px, x_right = x_left - d, +inf where unknown). Its
              non-occluded mask is not shipped; "nonocc" is derived from the GT by a z-buffer.
  boxes,fence procedural scene families NOT used in training (dcdp_capture.stereo.synth),
              seeds from 1e6 up (training draws seeds from 0), exact non-occluded masks.

Metrics: EPE (px), bad-1, bad-2 (% of pixels with error > 1 / 2 px), over every pixel with
ground truth ("dense": the methods must answer everywhere) and over non-occluded pixels.

    python tools/bench_stereo.py --model RUN/model.pt [--model ...] [--count 4] [--shift 2]
        [--row-align] [--speed] [--threads 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

MOTORCYCLE_MAX_DISP = 80  # Middlebury publishes ndisp = 270 at full size: 270 / 4, up to a multiple of 16
SYNTH_MAX_DISP = 192
HELDOUT_SEED0 = 1_000_000


def load_motorcycle():
    from skimage.data import stereo_motorcycle

    from dcdp_capture.stereo.metrics import nonoccluded_mask

    left, right, disp = stereo_motorcycle()
    valid = np.isfinite(disp)
    disp = np.where(valid, disp, 0).astype(np.float32)
    return {"name": "motorcycle", "left": left, "right": right, "disp": disp, "valid": valid,
            "nonocc": nonoccluded_mask(disp, valid), "max_disp": MOTORCYCLE_MAX_DISP}


def load_synth(family: str, k: int, size: tuple[int, int]):
    from dcdp_capture.stereo.synth import render_pair

    p = render_pair(HELDOUT_SEED0 + k, family, size, supersample=2)
    return {"name": f"{family}#{k}", "left": p.left, "right": p.right, "disp": p.disp, "valid": p.valid,
            "nonocc": p.nonocc, "max_disp": SYNTH_MAX_DISP}


def shift_vertically(img: np.ndarray, px: float) -> np.ndarray:
    """Content moves down by ``px`` (sub-pixel allowed), borders replicated."""
    import cv2

    if px == 0:
        return img
    M = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, px]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _shift_label(shift) -> str:
    return f"{shift:g}" if isinstance(shift, (int, float)) else str(shift)


def run_methods(methods, samples, shifts, row_align: bool = False):
    """Every method on every sample at every shift; with ``row_align`` each shifted pair once more
    after build-gt's row alignment (gt/row_align.py), reported as shift "P+aligned"."""
    from dcdp_capture.gt.row_align import align_right_rows, measure_row_offset
    from dcdp_capture.stereo.metrics import disparity_errors

    rows = []
    conditions = [(shift, False) for shift in shifts] + [(shift, True) for shift in shifts if row_align and shift]
    for s in samples:
        for shift, aligned in conditions:
            right = shift_vertically(s["right"], shift)
            if aligned:
                offset = measure_row_offset(s["left"], right, min_rms_px=0.5, scale=1.0)
                right = align_right_rows(right, offset)
                shift = f"{shift:g}+aligned"
                print(f"  {s['name']:<12} row offset {offset.coef[0]:+.2f} px ({offset.n_matches} matches, "
                      f"applied {offset.applied})", file=sys.stderr)
            for name, backend in methods:
                t0 = time.perf_counter()
                disp, _ = backend.disparity(s["left"], right, s["max_disp"])
                dt = time.perf_counter() - t0
                h, w = disp.shape
                assert disp.shape == s["disp"].shape and np.isfinite(disp).all()
                dense = disparity_errors(disp, s["disp"], s["valid"])
                nonocc = disparity_errors(disp, s["disp"], s["nonocc"])
                rows.append({"data": s["name"], "shift_px": shift, "method": name, "s_per_mpx": dt / (h * w / 1e6),
                             **{f"dense_{k}": v for k, v in dense.items() if k != "n_px"},
                             **{f"nonocc_{k}": v for k, v in nonocc.items() if k != "n_px"}})
                print(f"  {s['name']:<12} shift {_shift_label(shift)}  {name:<28} dense bad2 {dense['bad2_pct']:6.2f}%  "
                      f"EPE {dense['epe_px']:6.2f}  ({dt:.1f} s)", file=sys.stderr)
    return rows


def summarise(rows):
    """Mean over the samples of each (data family, shift, method)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        fam = r["data"].split("#")[0]
        groups.setdefault((fam, r["shift_px"], r["method"]), []).append(r)
    out = []
    for (fam, shift, method), rs in groups.items():
        keys = [k for k in rs[0] if k not in ("data", "shift_px", "method")]
        out.append({"data": fam, "n": len(rs), "shift_px": shift, "method": method,
                    **{k: float(np.mean([r[k] for r in rs])) for k in keys}})
    return out


def markdown(summary):
    head = "| data | n | shift px | method | dense EPE | dense bad-1 % | dense bad-2 % | nonocc EPE | nonocc bad-2 % | s/MP |"
    lines = [head, "|" + "---|" * 10]
    for r in summary:
        lines.append(f"| {r['data']} | {r['n']} | {_shift_label(r['shift_px'])} | {r['method']} | {r['dense_epe_px']:.2f} | "
                     f"{r['dense_bad1_pct']:.1f} | {r['dense_bad2_pct']:.1f} | {r['nonocc_epe_px']:.2f} | "
                     f"{r['nonocc_bad2_pct']:.1f} | {r['s_per_mpx']:.2f} |")
    return "\n".join(lines)


def speed_child(model: str, size: tuple[int, int], threads: int, confidence: bool, flip_check: bool = False) -> None:
    """Run one network or SGBM at ``size`` in this (fresh) process; print seconds and peak RSS as JSON."""
    import cv2
    import torch

    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    s = load_motorcycle()  # real texture, resized: only the timing and the memory matter here
    left = cv2.resize(s["left"], size, interpolation=cv2.INTER_CUBIC)
    right = cv2.resize(s["right"], size, interpolation=cv2.INTER_CUBIC)
    max_disp = int(np.ceil(MOTORCYCLE_MAX_DISP * size[0] / s["left"].shape[1] / 16) * 16)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0, c0 = time.perf_counter(), time.process_time()
    if model in ("sgbm", "sgbm-raw"):
        from dcdp_capture.stereo.sgbm import sgbm_disparity

        disp, _ = sgbm_disparity(left, right, max_disp, wls=model == "sgbm")
    else:
        from dcdp_capture.stereo.checkpoint import load_model
        from dcdp_capture.stereo.infer import predict

        disp, _ = predict(load_model(model), left, right, max_disp, confidence=confidence, flip_check=flip_check)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # ru_maxrss is in KiB on Linux
    print(json.dumps({"model": model, "size": list(size), "threads": threads, "confidence": confidence, "flip_check": flip_check,
                      "max_disp": max_disp, "wall_s": wall, "cpu_s": cpu, "peak_rss_gb": peak_gb,
                      "rss_before_gb": rss0 / 1024**2, "finite": bool(np.isfinite(disp).all())}))


def speed(models, size, threads):
    results = []
    for model in models:
        # a network: disparity only, + left-right confidence, + the upside-down pass (what build-gt runs)
        runs = ((False, False), (True, False), (True, True)) if model not in ("sgbm", "sgbm-raw") else ((False, False),)
        for conf, flip in runs:
            cmd = [sys.executable, __file__, "--speed-child", model, "--size", f"{size[0]}x{size[1]}",
                   "--threads", str(threads)] + (["--confidence"] if conf else []) + (["--flip-check"] if flip else [])
            env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
            results.append(json.loads(out.strip().splitlines()[-1]))
            r = results[-1]
            print(f"  speed {model} {size[0]}x{size[1]} conf={conf}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                  f"peak RSS {r['peak_rss_gb']:.2f} GB", file=sys.stderr)
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", action="append", default=[], help="network checkpoint (repeatable)")
    ap.add_argument("--no-sgbm", action="store_true")
    ap.add_argument("--families", default="boxes,fence")
    ap.add_argument("--count", type=int, default=4, help="procedural pairs per family")
    ap.add_argument("--synth-size", default="512x384")
    ap.add_argument("--shift", type=float, default=2.0, help="vertical shift of the right view (px) for the second run")
    ap.add_argument("--row-align", action="store_true", help="also run the shifted pairs after build-gt's row alignment")
    ap.add_argument("--speed", action="store_true", help="also time 2000x1500 in fresh processes (peak memory)")
    ap.add_argument("--size", default="2000x1500")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None, help="write all results here")
    ap.add_argument("--speed-child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--confidence", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--flip-check", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    if a.speed_child:
        speed_child(a.speed_child, size, a.threads, a.confidence, a.flip_check)
        return
    import cv2
    import torch

    from dcdp_capture.stereo.backends import get_backend

    torch.set_num_threads(a.threads)
    cv2.setNumThreads(a.threads)
    methods = ([] if a.no_sgbm else [("sgbm+wls", get_backend("sgbm"))]) + [(m, get_backend(m)) for m in a.model]
    syn = tuple(int(v) for v in a.synth_size.split("x"))
    samples = [load_motorcycle()] + [load_synth(f, k, syn) for f in a.families.split(",") if f for k in range(a.count)]
    rows = run_methods(methods, samples, [0.0, a.shift], row_align=a.row_align)
    summary = summarise(rows)
    result = {"command": " ".join(sys.argv), "threads": a.threads, "summary": summary, "rows": rows}
    if a.speed:
        result["speed"] = speed((["sgbm"] if not a.no_sgbm else []) + a.model, size, a.threads)
    print(markdown(summary))
    for r in result.get("speed", []):
        print(f"\n{r['model']} at {r['size'][0]}x{r['size'][1]}, {r['threads']} threads, confidence={r['confidence']}: "
              f"flip_check={r.get('flip_check', False)}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, peak RSS {r['peak_rss_gb']:.2f} GB", end="")
    print()
    if a.json:
        from dcdp_capture.fsutil import atomic_write_json

        atomic_write_json(a.json, result)


if __name__ == "__main__":
    main()
