#!/usr/bin/env python
"""Train build-gt's learned error model (gt/error_model.py) on simulated sessions with exact truth.

For each training session (simulated 1280x960, k1 = 0.05, calibrated by the real calibrate stage,
renders cached with tools/bench_build_gt.py's): every scene pair is rectified as build-gt does it
(gt.pair.rectified_stereo_pair), the stereo network runs at the stereo scale (cached, shared with
tools/probe_gt_mask.py), the simulator's exact rectified disparity gives the error, and the
features of gt.error_model.error_features are computed. An ErrorNet is then fitted
(gt.error_model.fit_error_net) and saved with the stereo weights' identity.

The sessions used here must be neither build-gt's benchmark session (seed 0) nor the pilot sessions
on which [gt] max_error_prob is chosen (seeds 1 and 2): the defaults train on seeds 11-14.

    .venv/bin/python tools/train_gt_error_model.py [--seeds 11,12,13,14] [--steps 1500]
        [--out dcdp_capture/weights/gt_error_dcdp-stereo-s2.pt]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

from bench_build_gt import sim_session  # noqa: E402
from probe_gt_mask import CachedBackend  # noqa: E402

from dcdp_capture.gt.build import load_geometry  # noqa: E402
from dcdp_capture.gt.confidence import lr_disagreement_px  # noqa: E402
from dcdp_capture.gt.error_model import SHIPPED_FILE, error_features, fit_error_net, save_error_model  # noqa: E402
from dcdp_capture.gt.pair import rectified_stereo_pair  # noqa: E402
from dcdp_capture.gt.truth_eval import TruthBackend  # noqa: E402
from dcdp_capture.fsutil import provenance  # noqa: E402
from dcdp_capture.stereo.backends import get_backend  # noqa: E402

HELD_OUT_SEEDS = {0, 1, 2}  # benchmark and pilot sessions


def session_samples(seed: int, size: tuple[int, int], pairs: int, views: int, backend, cache: Path):
    """[(features (C, H, W), error (H, W) with NaN where no truth)] for every pair of one session."""
    session = sim_session(cache, f"acc_{size[0]}x{size[1]}_p{pairs}_v{views}_s{seed}", size, pairs, views, seed, 0.05)
    g = load_geometry(session)
    tag = f"{session.root.name}_{hashlib.sha256(backend.identity.encode()).hexdigest()[:12]}"
    cached = CachedBackend(backend, cache / "stereo", tag)
    out = []
    for pid in session.complete_pairs("scenes")[:pairs]:
        inp = rectified_stereo_pair(session, pid, g)
        left, right, md = inp["left_small"], inp["right_small"], inp["max_disp_px"]
        disp, conf = cached.disparity(left, right, md)
        true, _ = TruthBackend(session, pid, g).disparity(left, right, md)
        err = np.where(np.isfinite(true) & (true > 0), np.abs(disp - true), np.nan).astype(np.float32)
        out.append((error_features(left, right, disp, lr_disagreement_px(conf, backend.lr_sigma_px, 1.0)), err))
        print(f"train-error-model: seed {seed} pair {pid}: {np.nanmean(err > 2) * 100:.1f} % of pixels off by > 2 px",
              file=sys.stderr, flush=True)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="11,12,13,14")
    ap.add_argument("--size", default="1280x960")
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0, help="training seed (crops, initial weights)")
    ap.add_argument("--model", default="shipped", help="the stereo weights whose errors are learned")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "dcdp_bench_build_gt")
    ap.add_argument("--out", type=Path, default=SHIPPED_FILE)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    if HELD_OUT_SEEDS & set(seeds):
        ap.error(f"seeds {sorted(HELD_OUT_SEEDS)} are the benchmark's and the pilots'; train on others")
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    import torch

    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    size = tuple(int(v) for v in args.size.lower().split("x"))
    backend = get_backend(args.model)
    t0 = time.perf_counter()
    samples = [s for seed in seeds for s in session_samples(seed, size, args.pairs, args.views, backend, args.cache)]
    say = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    net = fit_error_net([f for f, _ in samples], [e for _, e in samples], steps=args.steps, seed=args.seed, progress=say)
    meta = {"seeds": seeds, "size": args.size, "pairs_per_session": args.pairs, "steps": args.steps, "seed": args.seed,
            "provenance": provenance({}), "seconds": round(time.perf_counter() - t0, 1)}
    save_error_model(args.out, net, backend.identity, meta)
    say(f"train-error-model: wrote {args.out} ({len(samples)} pairs, {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
