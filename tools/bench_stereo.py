#!/usr/bin/env python3
"""Stereo benchmark on real and held-out procedural pairs: SGBM, the network, fused, adapted.

Every method runs through build-gt's own stage for a rectified pair (gt/rectified.py: row
alignment, stereo scale, backend, the [gt] trust rules), so its "dense" output is what
`dcdp disparity` writes and its "mask" what `dcdp disparity --mask` (and build-gt) trusts.

Data
  motorcycle  Middlebury 2014 "Motorcycle" as shipped by scikit-image (skimage.data.
              stereo_motorcycle(): 741x500, a quarter of the full resolution, disparity in
              quarter-resolution px, x_right = x_left - d, +inf where unknown). Its
              non-occluded mask is not shipped; "nonocc" is derived from the GT by a z-buffer.
  aloe        Middlebury 2006 "Aloe" as OpenCV ships it in samples/data (aloeL.jpg, aloeR.jpg, aloeGT.png:
              1282x1110 JPEG views, 8-bit GT in full-size px, 0 unknown; Debian's opencv-doc puts them in
              /usr/share/doc/opencv-doc/examples/data, --aloe-dir elsewhere). Used at half size (641x555,
              the rig's stereo-scale disparity range): views INTER_AREA, GT the mean of each 2x2 block whose
              four pixels are known, halved (so quantised to 0.5 px). Left out, with a note, when not found.
  boxes,fence procedural scene families NOT used in training (dcdp_capture.stereo.synth),
              seeds from 1e6 up (training draws seeds from 0), exact non-occluded masks.

Methods (``--method``, repeatable; default sgbm+wls, sgbm-lr, shipped, fused)
  sgbm+wls    OpenCV SGBM + WLS, both views padded on the left (stereo/sgbm.py); mask: [gt] sgbm rule
  sgbm-lr     SGBM alone (same padding and parameters); mask: its own left-right check
  sgbm-raw    the same SGBM answers through the [gt] rules (what build-gt --model sgbm-raw trusts)
  shipped, PATH, fused, fused:PATH
              the network / SGBM and the network together (stereo/fused.py); mask: the [gt] rules
  suffixes    +adapt (test-time adaptation on the pair itself first, [adapt] defaults; real
              pairs only unless --adapt-synth), @S ([gt] stereo_max_scale = S and match_detail
              off: @1 is the fixed 1x of the rows before 2026-12-23 21:58 UTC), @detail ([gt]
              match_detail on, the default since: the scale matched to the training renders'
              detail; no suffix = the [gt] defaults), -noflip (no
              upside-down pass), -fullchecks (the check passes with the 1/2 level, [gt]
              check_half_level = true: the default before 2026-12-23); both: -fullchecks-noflip

Conditions: the pair as is, and with the right view shifted down by ``--shift`` px (2); both go
through row alignment ([gt] row_align, on by default); ``--raw-shift`` adds the shifted pair with
row alignment off.

Each pair's left view is printed with its fine-octave share (gt/rectified.fine_octave_share) and the
factor [gt] match_detail would enlarge it by; ``--detail-ref`` only measures the training renders' share
(the reference, TRAINING_FINE_SHARE).

Metrics: EPE (px), bad-1, bad-2 (% of pixels with error > 1 / 2 px) over every pixel with ground
truth ("dense": the methods must answer everywhere) and over non-occluded pixels; the mask's
share of the ground-truth pixels and bad-2 among them; seconds per megapixel.

    python tools/bench_stereo.py [--method SPEC ...] [--count 4] [--shift 2] [--raw-shift]
        [--speed --model CKPT] [--threads 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np

from dcdp_capture.config import GtConfig

MOTORCYCLE_MAX_DISP = 80  # Middlebury publishes ndisp = 270 at full size: 270 / 4, up to a multiple of 16
ALOE_MAX_DISP = 112  # the GT's largest value, 211 full-size px, halved, up to a multiple of 16
ALOE_DIR = "/usr/share/doc/opencv-doc/examples/data"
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


def load_aloe(folder: str):
    """The half-size Aloe sample (module docstring), or None with a note on stderr when not found."""
    import cv2

    from dcdp_capture.stereo.metrics import nonoccluded_mask

    names = ("aloeL.jpg", "aloeR.jpg", "aloeGT.png")
    if not all(os.path.exists(os.path.join(folder, n)) for n in names):
        print(f"  aloe: left out ({', '.join(names)} not in {folder}: `apt-get install opencv-doc` or --aloe-dir)", file=sys.stderr)
        return None
    left, right = (cv2.cvtColor(cv2.imread(os.path.join(folder, n)), cv2.COLOR_BGR2RGB) for n in names[:2])
    gt = cv2.imread(os.path.join(folder, names[2]), cv2.IMREAD_UNCHANGED).astype(np.float32)
    h, w = (gt.shape[0] // 2) * 2, (gt.shape[1] // 2) * 2
    blocks = gt[:h, :w].reshape(h // 2, 2, w // 2, 2)
    valid = (blocks > 0).all(axis=(1, 3))
    disp = np.where(valid, blocks.mean(axis=(1, 3)) / 2.0, 0.0).astype(np.float32)
    half = (w // 2, h // 2)
    left, right = (cv2.resize(v[:h, :w], half, interpolation=cv2.INTER_AREA) for v in (left, right))
    return {"name": "aloe", "left": left, "right": right, "disp": disp, "valid": valid,
            "nonocc": nonoccluded_mask(disp, valid), "max_disp": ALOE_MAX_DISP}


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


@dataclass(frozen=True)
class Method:
    """One benchmark row's recipe: a backend spec and how the rectified-pair stage runs it."""

    label: str
    backend: str  # sgbm, sgbm-raw, shipped, PATH, fused, fused:PATH
    own_check: bool = False  # sgbm-lr: the mask is SGBM's own left-right check, not the [gt] rule
    adapt: bool = False
    max_scale: float = 1.0
    match_detail: bool = GtConfig.match_detail  # the [gt] default
    flip_check: bool = True
    check_half_level: bool = GtConfig.check_half_level  # the [gt] default

    @property
    def backend_key(self) -> tuple[str, bool, bool]:
        return self.backend, self.flip_check, self.check_half_level


def parse_method(spec: str) -> Method:
    """'NAME[+adapt][@S|@detail][-fullchecks][-noflip]' -> Method (module docstring)."""
    name, flip = (spec[: -len("-noflip")], False) if spec.endswith("-noflip") else (spec, True)
    name, full = (name[: -len("-fullchecks")], True) if name.endswith("-fullchecks") else (name, GtConfig.check_half_level)
    name, _, scale = name.partition("@")
    name, plus, _ = name.partition("+adapt")
    backend = {"sgbm+wls": "sgbm", "sgbm-lr": "sgbm-raw"}.get(name, name)
    # no suffix: the [gt] defaults; @detail: the detail rule named; @S: the size rule alone, up to S
    detail = GtConfig.match_detail if not scale else scale == "detail"
    max_scale = float(scale) if scale and scale != "detail" else 1.0
    return Method(spec, backend, own_check=name == "sgbm-lr", adapt=bool(plus), max_scale=max_scale, match_detail=detail,
                  flip_check=flip, check_half_level=full)


def make_backends(methods: list[Method]):
    from dcdp_capture.stereo.backends import get_backend

    made = {}
    for m in methods:
        if m.backend_key not in made:
            net = m.backend not in ("sgbm", "sgbm-raw")
            made[m.backend_key] = get_backend(m.backend, flip_check=m.flip_check and net, check_half_level=m.check_half_level)
    return made


def run_method(m: Method, backend, left, right, max_disp: int, row_align: bool, real: bool, adapt_synth: bool):
    """(dense disparity, trust mask, seconds, row offset) of one method on one pair, or None (an adapted
    method on a procedural pair without --adapt-synth)."""
    from dcdp_capture.config import AdaptConfig
    from dcdp_capture.gt.adapt import adapt_to_pair
    from dcdp_capture.gt.rectified import is_learned, stereo_inputs, stereo_on

    if m.adapt and not (real or adapt_synth):
        return None
    gt = GtConfig(row_align=row_align, stereo_max_scale=m.max_scale, match_detail=m.match_detail)
    t0 = time.perf_counter()
    inputs = stereo_inputs(left, right, gt, max_disp_px=max_disp, row_align_scale=1.0, learned=is_learned(backend))
    if m.adapt:
        backend = adapt_to_pair(backend, inputs, AdaptConfig())
    out = stereo_on(inputs, backend, gt)
    trusted = out.trusted
    if m.own_check:  # SGBM's own left-right check (its confidence is 1 where it passed, 0 elsewhere)
        import cv2

        trusted = cv2.resize((out.conf_small > 0).astype(np.uint8), inputs.full_size, interpolation=cv2.INTER_NEAREST) > 0
    return out.disparity, trusted, time.perf_counter() - t0, out.row_offset


def run_methods(methods: list[Method], samples, shift: float, raw_shift: bool = False, adapt_synth: bool = False):
    """Every method on every sample: as is, shifted by ``shift`` (row alignment on), and with
    ``raw_shift`` shifted without row alignment ("P raw")."""
    from dcdp_capture.stereo.metrics import disparity_errors

    backends = make_backends(methods)
    rows = []
    conditions = [(0.0, True), (shift, True)] + ([(shift, False)] if raw_shift else [])
    for s in samples:
        real = "#" not in s["name"]
        for px, align in conditions:
            right = shift_vertically(s["right"], px)
            label = f"{px:g}" + ("" if align or not px else " raw")
            for m in methods:
                res = run_method(m, backends[m.backend_key], s["left"], right, s["max_disp"], align, real, adapt_synth)
                if res is None:
                    continue
                disp, trusted, dt, offset = res
                h, w = disp.shape
                assert disp.shape == s["disp"].shape and np.isfinite(disp).all()
                dense = disparity_errors(disp, s["disp"], s["valid"])
                nonocc = disparity_errors(disp, s["disp"], s["nonocc"])
                masked = disparity_errors(disp, s["disp"], s["valid"] & trusted)
                share = 100.0 * masked["n_px"] / max(dense["n_px"], 1)
                rows.append({"data": s["name"], "shift_px": label, "method": m.label, "s_per_mpx": dt / (h * w / 1e6),
                             "row_offset_px": offset.coef[0] if offset and offset.applied else 0.0,
                             **{f"dense_{k}": v for k, v in dense.items() if k != "n_px"},
                             **{f"nonocc_{k}": v for k, v in nonocc.items() if k != "n_px"},
                             "mask_share_pct": share, "mask_bad2_pct": masked["bad2_pct"]})
                print(f"  {s['name']:<12} shift {label:<5} {m.label:<22} dense bad2 {dense['bad2_pct']:6.2f}%  EPE "
                      f"{dense['epe_px']:5.2f}  mask {share:5.1f}% @ bad2 {masked['bad2_pct']:5.2f}%  ({dt:.1f} s)",
                      file=sys.stderr, flush=True)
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
    head = ("| data | n | shift px | method | dense EPE | dense bad-1 % | dense bad-2 % | nonocc EPE | nonocc bad-2 % "
            "| mask share % | mask bad-2 % | s/MP |")
    lines = [head, "|" + "---|" * 12]
    for r in summary:
        lines.append(f"| {r['data']} | {r['n']} | {r['shift_px']} | {r['method']} | {r['dense_epe_px']:.2f} | "
                     f"{r['dense_bad1_pct']:.1f} | {r['dense_bad2_pct']:.2f} | {r['nonocc_epe_px']:.2f} | "
                     f"{r['nonocc_bad2_pct']:.1f} | {r['mask_share_pct']:.1f} | {r['mask_bad2_pct']:.2f} | {r['s_per_mpx']:.2f} |")
    return "\n".join(lines)


def speed_child(model: str, size: tuple[int, int], threads: int, confidence: bool, flip_check: bool = False,
                check_half_level: bool = GtConfig.check_half_level) -> None:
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
        from dcdp_capture.stereo.backends import network_backend
        from dcdp_capture.stereo.infer import predict

        net = network_backend(model, flip_check=flip_check, check_half_level=check_half_level)  # loading timed too, as before

        disp, _ = predict(net.model, left, right, max_disp, confidence=confidence, flip_check=flip_check,
                          check_iters=net.check_iters)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # ru_maxrss is in KiB on Linux
    print(json.dumps({"model": model, "size": list(size), "threads": threads, "confidence": confidence, "flip_check": flip_check,
                      "check_half_level": check_half_level, "max_disp": max_disp, "wall_s": wall, "cpu_s": cpu, "peak_rss_gb": peak_gb,
                      "rss_before_gb": rss0 / 1024**2, "finite": bool(np.isfinite(disp).all())}))


def speed(models, size, threads):
    results = []
    for model in models:
        # a network: disparity only, + left-right confidence, + the upside-down pass (what build-gt runs), the
        # last two with the check passes at the 1/2 level as well ([gt] check_half_level = true, the old default)
        runs = (((False, False, False), (True, False, False), (True, True, False), (True, False, True), (True, True, True))
                if model not in ("sgbm", "sgbm-raw") else ((False, False, False),))
        for conf, flip, full in runs:
            cmd = [sys.executable, __file__, "--speed-child", model, "--size", f"{size[0]}x{size[1]}",
                   "--threads", str(threads)] + (["--confidence"] if conf else []) + (["--flip-check"] if flip else []) \
                + (["--full-checks"] if full else [])
            env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True).stdout
            results.append(json.loads(out.strip().splitlines()[-1]))
            r = results[-1]
            print(f"  speed {model} {size[0]}x{size[1]} conf={conf} flip={flip} full_checks={full}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                  f"peak RSS {r['peak_rss_gb']:.2f} GB", file=sys.stderr)
    return results


# the renders that fix the reference: the six training families at the training render size, seeds no training used
DETAIL_REF_FAMILIES = ("planes", "thin", "weak", "photo", "clutter", "flat")
DETAIL_REF_SEED0, DETAIL_REF_COUNT, DETAIL_REF_SIZE = 2_000_000, 16, (480, 320)


def detail_reference() -> None:
    """Print the fine-octave share of the training families' renders and their mean (TRAINING_FINE_SHARE)."""
    from dcdp_capture.gt.rectified import TRAINING_FINE_SHARE, fine_octave_share
    from dcdp_capture.stereo.synth import render_pair

    means = []
    for fam in DETAIL_REF_FAMILIES:
        v = [fine_octave_share(render_pair(DETAIL_REF_SEED0 + k, fam, DETAIL_REF_SIZE, supersample=2).left)
             for k in range(DETAIL_REF_COUNT)]
        means.append(float(np.mean(v)))
        print(f"{fam:<8} {means[-1]:.4f} (min {min(v):.3f}, max {max(v):.3f}, {len(v)} renders)", flush=True)
    print(f"mean {np.mean(means):.4f} (TRAINING_FINE_SHARE = {TRAINING_FINE_SHARE})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", action="append", default=[], help="method spec (repeatable; module docstring)")
    ap.add_argument("--model", action="append", default=[], help="a network checkpoint to add (repeatable; --speed times these)")
    ap.add_argument("--no-sgbm", action="store_true", help="--speed: leave SGBM out")
    ap.add_argument("--real", default="motorcycle,aloe", help="real pairs (motorcycle, aloe; comma-separated)")
    ap.add_argument("--aloe-dir", default=ALOE_DIR, help="folder with OpenCV's aloeL.jpg, aloeR.jpg, aloeGT.png")
    ap.add_argument("--families", default="boxes,fence")
    ap.add_argument("--count", type=int, default=4, help="procedural pairs per family")
    ap.add_argument("--synth-size", default="512x384")
    ap.add_argument("--shift", type=float, default=2.0, help="vertical shift of the right view (px) for the second run")
    ap.add_argument("--raw-shift", action="store_true", help="also run the shifted pairs without row alignment")
    ap.add_argument("--adapt-synth", action="store_true", help="+adapt methods on the procedural pairs too (minutes each)")
    ap.add_argument("--speed", action="store_true", help="also time 2000x1500 in fresh processes (peak memory)")
    ap.add_argument("--size", default="2000x1500")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None, help="write all results here")
    ap.add_argument("--detail-ref", action="store_true", help="only: the training renders' fine-octave share (TRAINING_FINE_SHARE)")
    ap.add_argument("--speed-child", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--confidence", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--flip-check", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--full-checks", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    if a.speed_child:
        speed_child(a.speed_child, size, a.threads, a.confidence, a.flip_check, a.full_checks)
        return
    import cv2
    import torch

    torch.set_num_threads(a.threads)
    cv2.setNumThreads(a.threads)
    if a.detail_ref:
        detail_reference()
        return
    specs = a.method or ["sgbm+wls", "sgbm-lr", "shipped", "fused"]
    methods = [parse_method(m) for m in specs + a.model]
    syn = tuple(int(v) for v in a.synth_size.split("x"))
    real = {"motorcycle": load_motorcycle, "aloe": lambda: load_aloe(a.aloe_dir)}
    unknown = [n for n in a.real.split(",") if n and n not in real]
    if unknown:
        ap.error(f"--real: unknown pair(s) {', '.join(unknown)} (motorcycle, aloe)")
    samples = [real[n]() for n in a.real.split(",") if n]
    samples = [s for s in samples if s is not None]
    samples += [load_synth(f, k, syn) for f in a.families.split(",") if f for k in range(a.count)]
    from dcdp_capture.gt.rectified import detail_factor, fine_octave_share

    details = {}
    for s in samples:  # what [gt] match_detail sees: the left view at the stereo scale it would otherwise run at
        details[s["name"]] = {"fine_share": round(fine_octave_share(s["left"]), 4), "detail_factor": detail_factor(s["left"])}
        print(f"  {s['name']:<12} fine-octave share {details[s['name']]['fine_share']:.3f}, match_detail factor "
              f"{details[s['name']]['detail_factor']:g}", file=sys.stderr)
    rows = run_methods(methods, samples, a.shift, raw_shift=a.raw_shift, adapt_synth=a.adapt_synth)
    summary = summarise(rows)
    result = {"command": " ".join(sys.argv), "threads": a.threads, "detail": details, "summary": summary, "rows": rows}
    if a.speed:
        result["speed"] = speed((["sgbm"] if not a.no_sgbm else []) + a.model, size, a.threads)
    print(markdown(summary))
    for r in result.get("speed", []):
        print(f"\n{r['model']} at {r['size'][0]}x{r['size'][1]}, {r['threads']} threads, confidence={r['confidence']}: "
              f"flip_check={r.get('flip_check', False)}, check_half_level={r.get('check_half_level', True)}: "
              f"{r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, peak RSS {r['peak_rss_gb']:.2f} GB", end="")
    print()
    if a.json:
        from dcdp_capture.fsutil import atomic_write_json

        atomic_write_json(a.json, result)


if __name__ == "__main__":
    main()
