#!/usr/bin/env python
"""Benchmark of ``dcdp build-gt``: ground-truth accuracy, build time, DataLoader throughput.

1. Accuracy: a simulated textured session (default 1280x960, k1 = 0.05, 6 scene pairs),
   calibrated at half resolution with the real ``calibrate_session`` (estimated, not true,
   calibration), built with each ``--model`` (default: the shipped network, then SGBM) and each
   back-projection (``exact``, ``sign``).
   Error: inverse depth in the cropped original plane in disparity pixels,
   f_rect·B·|1/Z − 1/Z_true| (gt/truth_eval.py): median, bad-2 inside the mask, share of the
   truth-valid pixels the mask keeps, the share of those with no match in the right view (left
   margin, occlusion) and the kept share of the others. The same with the simulator's exact rectified disparity
   as the backend isolates the back-projection itself; plus the sign-vs-exact geometric figure,
   errors in the outer zone (strongest distortion) and near true depth edges. ``--phone-pairs``:
   the same exact-disparity comparison at 4000x3000 with the true calibration.
2. Build time of a 20-pair 640x480 session (SGBM and the shipped network by default), with 1 and
   2 workers (``--force`` rebuilds).
3. A torch DataLoader with 2 workers reading random 256x192 crops (``ShardDataset``) from the
   accuracy session's shards: samples / s.

Renders are cached under --cache (outside the repository; default /tmp/dcdp_bench_build_gt).

    .venv/bin/python tools/bench_build_gt.py [--size 1280x960] [--pairs 6] [--views 16] [--phone-pairs 1]
        [--model shipped,sgbm|CKPT,...] [--speed-model sgbm,shipped] [--speed-only] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from dcdp_capture.config import BoardConfig, GtConfig, dump_toml
from dcdp_capture.fsutil import atomic_write_text
from dcdp_capture.gt.build import build_session, load_geometry
from dcdp_capture.gt.pair import build_pair, load_pair
from dcdp_capture.gt.truth_eval import (
    TruthBackend,
    any_under,
    evaluate_shards_against_truth,
    pair_error_map_px,
    pair_errors_px,
    right_view_unmatched,
    sample_grid,
    true_inv_depth_on_grid,
)
from dcdp_capture.session import Session
from dcdp_capture.testing.calib_truth import write_true_calibration

BOARD = BoardConfig(cols=9, rows=6, square_mm=25.0)


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def emit_json(results: dict, path: Path | None) -> None:
    """The results as JSON on stdout, and into ``path`` when given."""
    text = json.dumps(results, indent=2)
    print(text)
    if path:
        path.write_text(text + "\n")


def with_current_gt_defaults(session: Session) -> Session:
    """A per-backend copy of a cached session with its [gt] set to this code's defaults (its backend kept),
    so the benchmark measures what a new session would get; a changed [gt] changes every pair's key, so
    the pairs are rebuilt. (The cached base session is left alone: its calibration hashes session.toml.)"""
    gt = GtConfig(stereo_model=session.config.gt.stereo_model)
    if session.config.gt != gt:
        config = dataclasses.replace(session.config, gt=gt)
        atomic_write_text(session.config_path, dump_toml(config, header=f"dcdp session '{session.root.name}'"))
        session = Session(session.root)
    return session


def sim_session(cache: Path, name: str, size: tuple[int, int], pairs: int, views: int, seed: int, k1: float,
                misalign_px: float = 0.0) -> Session:
    """A cached simulated session (rendered once), calibrated with the real calibrate stage.

    ``misalign_px``: the scene pairs' right camera pitched after calibration by that many px
    (SimRigConfig.scene_misalign_px: rows off by about that much after rectification).
    """
    from dcdp_capture.demo import simulated_session
    from dcdp_capture.sim import SimRigConfig

    rig = SimRigConfig(size=size, seed=seed, k1=k1, scene_misalign_px=misalign_px)
    return simulated_session(cache / name, rig, pairs, views, gt=GtConfig(stereo_model="sgbm"), progress=lambda m: say(f"bench: {m}"))


def error_map_px(session: Session, pair_id: str, sample: dict, g) -> np.ndarray:
    """(H, W) error in disparity px on the sample grid, NaN outside mask ∩ truth (gt/truth_eval.py)."""
    return pair_error_map_px(session, pair_id, sample, g.f_rect_px, g.baseline_mm, g.image_size)[0]


def near_true_edge(session: Session, pair_id: str, g, radius: int = 3) -> np.ndarray:
    """(H, W) bool on the sample grid: within ``radius`` px of a true depth edge (> 5 % jump) or of no truth."""
    import cv2

    inv, ok = true_inv_depth_on_grid(session, pair_id, g.image_size)
    jump = np.maximum(np.abs(np.diff(inv, axis=1, prepend=inv[:, :1])), np.abs(np.diff(inv, axis=0, prepend=inv[:1])))
    edge = ((jump > 0.05 * np.maximum(inv, 1e-6)) | ~ok).astype(np.uint8)
    return cv2.dilate(edge, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)) > 0


def outer_zone(shape: tuple[int, int], fraction: float = 0.8) -> np.ndarray:
    """Pixels farther from the centre than ``fraction`` of the corner distance (where distortion is largest)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - (w - 1) / 2, yy - (h - 1) / 2)
    return r > fraction * r.max()


def scores_by_zone(maps: list[np.ndarray]) -> dict:
    e = np.concatenate([m[np.isfinite(m)] for m in maps])
    outer = np.concatenate([m[outer_zone(m.shape) & np.isfinite(m)] for m in maps])
    return {"median_px": float(np.median(e)), "mean_px": float(np.mean(e)), "p95_px": float(np.percentile(e, 95)),
            "bad1_pct": float(100 * (e > 1).mean()), "bad2_pct": float(100 * (e > 2).mean()),
            "outer_median_px": float(np.median(outer)), "outer_mean_px": float(np.mean(outer)), "outer_pixels": int(outer.size)}


def truth_backend_scores(session: Session, method: str) -> dict:
    g = load_geometry(session)
    maps, kept = [], []
    for pid in session.complete_pairs("scenes"):
        sample = build_pair(session, pid, g, TruthBackend(session, pid, g), method).sample
        maps.append(error_map_px(session, pid, sample, g))
        kept.append(pair_errors_px(session, pid, sample, g.f_rect_px, g.baseline_mm, g.image_size)[1])
    return {**scores_by_zone(maps), "kept_pct": float(100 * np.mean(kept))}


def no_match_on_grid(session: Session, pair_id: str, g) -> np.ndarray:
    """(H, W) bool on the sample grid: some full-resolution pixel under it has no match in the right view."""
    margin, occluded = right_view_unmatched(session, pair_id, g)
    return any_under(margin | occluded, sample_grid(session, pair_id, g.image_size))


def built_zone_scores(session: Session, no_match: dict[str, np.ndarray]) -> dict:
    """The built samples' errors, overall, in the outer zone, near true depth edges; masked share by column;
    the share of truth-valid pixels without a match in the right view, and the kept share of the others."""
    g = load_geometry(session)
    maps, kept_cols, bad_near, bad_all = [], [], 0, 0
    truth_n = nomatch_n = kept_matchable_n = 0
    for pid in session.complete_pairs("scenes"):
        with np.load(session.pairs_dir / f"{pid}.npz") as data:
            sample = {"inv_depth": data["sample_inv_depth"], "mask": data["sample_mask"]}
        maps.append(error_map_px(session, pid, sample, g))
        kept_cols.append(np.isfinite(maps[-1]).mean(axis=0))
        bad = np.isfinite(maps[-1]) & (maps[-1] > 2)
        bad_near += int((bad & near_true_edge(session, pid, g)).sum())
        bad_all += int(bad.sum())
        if pid not in no_match:
            no_match[pid] = no_match_on_grid(session, pid, g)
        ok = error_map_px(session, pid, {"inv_depth": sample["inv_depth"], "mask": np.ones_like(sample["mask"])}, g)
        ok = np.isfinite(ok)  # truth-valid pixels of the grid
        truth_n += int(ok.sum())
        nomatch_n += int((ok & no_match[pid]).sum())
        kept_matchable_n += int((np.isfinite(maps[-1]) & ~no_match[pid]).sum())
    cols = np.mean(kept_cols, axis=0)
    tenth = max(1, len(cols) // 10)
    return {**scores_by_zone(maps), "bad2_near_true_edge_pct": 100 * bad_near / max(bad_all, 1),
            "kept_share_left_tenth_pct": float(100 * cols[:tenth].mean()), "kept_share_rest_pct": float(100 * cols[tenth:].mean()),
            "no_match_pct": 100 * nomatch_n / max(truth_n, 1),
            "kept_of_matchable_pct": 100 * kept_matchable_n / max(truth_n - nomatch_n, 1)}


def model_label(model: str) -> str:
    return {"sgbm": "sgbm", "shipped": "network", "fused": "fused"}.get(model, f"network:{Path(model).stem}")


def bench_accuracy(cache: Path, size, pairs: int, views: int, seed: int, k1: float,
                   models: list[str]) -> tuple[dict, Session]:
    base = sim_session(cache, f"acc_{size[0]}x{size[1]}_p{pairs}_v{views}_s{seed}", size, pairs, views, seed, k1)
    out: dict = {"size": list(size), "pairs": pairs, "calib_views": views, "seed": seed, "k1": k1, "stereo_models": models}
    calib = json.loads((base.calibration_path).read_text())
    out["calibration"] = {"rms_px": calib["rms_px"], "views_used": len(calib["views_used"]), "calib_scale": calib["calib_scale"]}
    first = None
    no_match: dict[str, np.ndarray] = {}  # truth only: shared by every backend and method
    for model in models:
        label = model_label(model)
        for method in ("exact", "sign"):
            root = cache / f"{base.root.name}_{label.replace(':', '_')}_{method}"
            same = root.exists() and (root / "out" / "calibration.json").read_bytes() == base.calibration_path.read_bytes()
            if not same:  # a copy per backend and method: each keeps its own out/pairs (resumable across runs)
                shutil.rmtree(root, ignore_errors=True)
                shutil.copytree(base.root, root)
            s = with_current_gt_defaults(Session(root))
            shutil.rmtree(s.shards_dir, ignore_errors=True)  # rewritten with the current writer defaults
            t0 = time.perf_counter()
            summary = build_session(s, method=method, model=model, workers=1, progress=say)
            build_s = time.perf_counter() - t0
            scores = evaluate_shards_against_truth(s, [s.root / p for p in summary.shards])
            out[f"{label}_{method}"] = {**scores, "zones": built_zone_scores(s, no_match), "rebuilt_pairs": summary.rebuilt_now,
                                        "build_s": round(build_s, 1)}
            if f"truth_{method}" not in out:
                out[f"truth_{method}"] = truth_backend_scores(s, method)
            out["sign_vs_exact_px"] = summary.sign_vs_exact_px
            first = first or s
            say(f"bench: {label} {method}: {out[f'{label}_{method}']}")
    with np.load(first.pairs_dir / f"{first.complete_pairs('scenes')[0]}.npz") as data:
        out["stereo_size"] = list(data["disp_small"].shape[::-1])
    return out, first


def phone_session(cache: Path, pairs: int, seed: int, k1: float) -> Session:
    """A cached simulated 4000x3000 session (the phone's 12 MP) with the simulator's true calibration."""
    from dcdp_capture.demo import rendered_session
    from dcdp_capture.sim import SimRigConfig

    rig = SimRigConfig(size=(4000, 3000), seed=seed, k1=k1, supersample=1)
    s = rendered_session(cache / f"phone_4000x3000_p{pairs}_s{seed}", rig, pairs, 0, gt=GtConfig(stereo_model="sgbm"), workers=1,
                         progress=lambda m: say(f"bench: {m}"))
    if not (s.maps_path).exists():
        write_true_calibration(s)
    return s


# build-gt's stages, each the functions whose cumulative time it is (cProfile; the first match per stage)
PROFILE_STAGES = (
    ("decode (PNG/JPEG, DP views)", ("gt/pair.py:load_pair",)),
    ("rectify (remap, full resolution)", ("gt/pair.py:rectify",)),
    ("row offset (SIFT matches, affine fit)", ("gt/row_align.py:measure_row_offset",)),
    ("to the stereo scale", ("gt/rectified.py:to_stereo_scale",)),
    ("network passes (all, side by side)", ("stereo/passes.py:run_passes",)),
    ("SGBM", ("stereo/sgbm.py:sgbm_disparity",)),
    ("confidence and trust mask", ("gt/confidence.py:confident_mask",)),
    ("disparity back to full size", ("gt/rectified.py:upsample_disparity",)),
    ("back-projection maps (once per session)", ("gt/backproject.py:original_to_rectified",)),
    ("back-projection (sampling, depth)", ("gt/backproject.py:sample_disparity", "gt/backproject.py:depth_along_original_axis")),
    ("onto the DP grid (resampling)", ("gt/resample.py:resample_masked", "gt/resample.py:resample_image")),
)


def bench_profile(cache: Path, seed: int, k1: float, model: str, overrides: dict[str, str] | None = None) -> dict:
    """One 12 MP simulated pair through build-gt's pair stage under cProfile, with [gt] defaults (but
    ``overrides``, KEY -> VALUE as text) and ``model``; SGBM on the same stereo inputs, timed alone, for
    the ratio; the shard write timed apart."""
    import cProfile
    import pstats

    from probe_gt_mask import with_gt  # tools/ is the script's folder

    from dcdp_capture.gt.rectified import gt_backend, stereo_inputs
    from dcdp_capture.shards.writer import ShardWriter
    from dcdp_capture.stereo.sgbm import sgbm_disparity

    base = phone_session(cache, 2, seed, k1)  # the first pair of the session bench_workers builds
    session = base.with_config(dataclasses.replace(base.config, gt=GtConfig(stereo_model=model)))  # this code's [gt] defaults
    session = with_gt(session, overrides or {})
    gt = session.config.gt
    pid = session.complete_pairs("scenes")[0]
    backend = gt_backend(gt, model)
    geometry = load_geometry(session)
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    result = build_pair(session, pid, geometry, backend, "exact")
    profile.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(profile)
    cum = {}
    for (path, _line, name), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():
        key = f"{'/'.join(Path(path).parts[-2:])}:{name}"
        cum[key] = cum.get(key, 0.0) + ct
    stages = {label: round(sum(cum.get(k, 0.0) for k in keys), 2) for label, keys in PROFILE_STAGES}
    stages["other"] = round(total - sum(stages.values()), 2)
    for label, s in stages.items():
        say(f"bench: profile {label:<42} {s:7.2f} s  ({100 * s / total:4.1f} %)")
    # SGBM on the pair as build-gt hands it to a backend (rows aligned, at the stereo scale)
    pair = load_pair(session, pid, geometry.image_size)
    rect_l, rect_r = geometry.rectify(pair.left, pair.right)
    inputs = stereo_inputs(rect_l, rect_r, gt, max_disp_px=geometry.max_disparity_px(gt.min_depth_m))
    t1 = time.perf_counter()
    sgbm_disparity(inputs.left, inputs.right, inputs.max_disp, wls=True)
    sgbm_s = time.perf_counter() - t1
    with tempfile.TemporaryDirectory() as tmp:
        t2 = time.perf_counter()
        h, w = result.sample["mask"].shape
        dp = session.config.dp
        attrs = {"source": "bench", "K": result.K_out, "provenance": {}, "dp_axis": dp.axis, "dp_sign": dp.sign,
                 "dp_black_level": dp.black_level, "dp_white_level": dp.white_level}
        with ShardWriter(Path(tmp) / "p.h5", "rgbdpd", (h, w), attrs, optional=("disparity", "confidence")) as writer:
            writer.add(result.sample, pid, {})
        write_s = time.perf_counter() - t2
    out = {"model": model, "size": [4000, 3000], "stereo_scale": result.stereo.scale, "total_s": round(total, 2),
           "stages_s": stages, "shard_write_s": round(write_s, 2), "sgbm_same_inputs_s": round(sgbm_s, 2),
           "ratio_to_sgbm": round(total / sgbm_s, 1), "torch_threads": __import__("torch").get_num_threads()}
    say(f"bench: profile total {total:.1f} s for one 12 MP pair ({model}); SGBM+WLS on the same inputs {sgbm_s:.1f} s")
    return out


def bench_workers(cache: Path, seed: int, k1: float, model: str, pairs: int = 2) -> dict:
    """build-gt on ``pairs`` 12 MP pairs: 1 worker with 1 thread (the default before 2026-12-18), 1
    worker with the machine's threads (the default now), and one worker per core with 1 thread each."""
    from dcdp_capture.gt.build import worker_threads

    session = phone_session(cache, pairs, seed, k1)  # session.toml: this code's [gt] defaults but the backend
    cores = worker_threads(1)
    out = {"cores": cores}
    for workers, threads in ((1, 1), (1, cores), (cores, 1)):
        t0 = time.perf_counter()
        build_session(session, model=model, workers=workers, threads=threads, force=True)
        key = f"workers_{workers}_threads_{threads}_s_per_pair"
        out[key] = round((time.perf_counter() - t0) / pairs, 1)
        say(f"bench: {pairs} 12 MP pairs, {model}, {workers} worker(s) x {threads} thread(s): {out[key]} s per pair")
    return out


def bench_phone_backprojection(cache: Path, pairs: int, seed: int, k1: float) -> dict:
    """exact vs sign at the phone's 12 MP with the exact disparity (true calibration): the back-projection alone."""
    s = phone_session(cache, pairs, seed, k1)
    out = {"size": [4000, 3000], "pairs": pairs, "k1": k1}
    for method in ("exact", "sign"):
        out[f"truth_{method}"] = truth_backend_scores(s, method)
        say(f"bench: 12 MP, {method}: {out[f'truth_{method}']}")
    from dcdp_capture.gt.backproject import sign_method_error

    g = load_geometry(s)
    out["sign_vs_exact_px"] = sign_method_error(g.image_size, g.calibration.K_left, g.calibration.D_left, g.calibration.R1, g.calibration.P1)
    return out


def bench_build_time(cache: Path, seed: int, models: list[str]) -> dict:
    s = sim_session(cache, f"speed_640x480_p20_v14_s{seed}", (640, 480), 20, 14, seed, 0.05)
    times = {}
    for model in models:
        for workers in (1, 2):
            t0 = time.perf_counter()
            build_session(s, model=model, workers=workers, force=True)
            key = f"workers_{workers}_s" if model == "sgbm" else f"{model_label(model)}_workers_{workers}_s"
            times[key] = round(time.perf_counter() - t0, 1)
            say(f"bench: 20-pair 640x480 build, {model}, {workers} worker(s): {times[key]} s")
    return times


def bench_loader(session: Session, samples: int, crop_hw=(192, 256)) -> dict:
    import torch
    from torch.utils.data import DataLoader

    from dcdp_capture.shards.dataset import ShardDataset

    shards = sorted((session.shards_dir).glob("*.h5"))
    ds = ShardDataset(shards, crop_hw=crop_hw, flip=True, seed=0)
    repeats = max(1, samples // len(ds))
    sampler = torch.utils.data.RandomSampler(ds, replacement=True, num_samples=repeats * len(ds))
    loader = DataLoader(ds, batch_size=8, sampler=sampler, num_workers=2, persistent_workers=False)
    it = iter(loader)
    next(it)  # worker start-up and file opening are not what we measure
    n, t0 = 0, time.perf_counter()
    for batch in it:
        n += batch["inv_depth"].shape[0]
    dt = time.perf_counter() - t0
    # what one sample costs a worker in CPU time (independent of other jobs on a shared machine)
    ds.set_epoch(1)
    c0, k = time.process_time(), 200
    for i in range(k):
        ds[i % len(ds)]
    per_cpu_s = k / (time.process_time() - c0)
    h, w = ds.readers[0].size_hw
    return {"samples": n, "samples_per_s": round(n / dt, 1), "crop": f"{crop_hw[1]}x{crop_hw[0]}", "sample_size": f"{w}x{h}",
            "workers": 2, "batch_size": 8, "samples_per_cpu_s_one_worker": round(per_cpu_s, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1280x960")
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--k1", type=float, default=0.05)
    ap.add_argument("--loader-samples", type=int, default=800)
    ap.add_argument("--skip-speed", action="store_true", help="accuracy and DataLoader only")
    ap.add_argument("--phone-pairs", type=int, default=1, help="12 MP pairs for the exact-vs-sign check (0: skip)")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "dcdp_bench_build_gt")
    ap.add_argument("--model", default="fused,shipped,sgbm",
                    help="stereo backends for the accuracy part, comma-separated: fused, shipped, sgbm or a checkpoint path")
    ap.add_argument("--speed-model", default="sgbm,fused", help="stereo backends for the build-time part, comma-separated")
    ap.add_argument("--speed-only", action="store_true", help="the build-time part alone")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--profile", action="store_true", help="only: one 12 MP pair's stages under cProfile (--profile-model), beside SGBM")
    ap.add_argument("--profile-model", default="fused")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="--profile: override a [gt] key")
    ap.add_argument("--workers-12mp", type=int, default=0, metavar="N", help="only: build N 12 MP pairs with 1 and with 2 workers")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args.cache.mkdir(parents=True, exist_ok=True)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    results = {"machine": f"{platform.node()} ({os.cpu_count()} CPUs)", "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
               "command": "python tools/bench_build_gt.py " + " ".join(sys.argv[1:])}
    if args.profile or args.workers_12mp:
        if args.profile:
            overrides = dict(kv.split("=", 1) for kv in args.set)
            results["profile_12mp"] = bench_profile(args.cache, args.seed, args.k1, args.profile_model, overrides) | {"set": overrides}
        if args.workers_12mp:
            results["workers_12mp"] = bench_workers(args.cache, args.seed, args.k1, args.profile_model, args.workers_12mp)
        emit_json(results, args.json)
        return
    if not args.speed_only:
        results["accuracy"], exact_session = bench_accuracy(args.cache, size, args.pairs, args.views, args.seed, args.k1,
                                                                   args.model.split(","))
        results["loader"] = bench_loader(exact_session, args.loader_samples)
        say(f"bench: DataLoader {results['loader']}")
        if args.phone_pairs:
            results["phone_12mp_exact_disparity"] = bench_phone_backprojection(args.cache, args.phone_pairs, args.seed, args.k1)
    if not args.skip_speed:
        results["build_time_640x480_20_pairs"] = bench_build_time(args.cache, args.seed, args.speed_model.split(","))
    emit_json(results, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
