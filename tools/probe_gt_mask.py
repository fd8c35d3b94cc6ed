#!/usr/bin/env python
"""Where build-gt's mask loses the truth-valid pixels, term by term, on a simulated session.

For every scene pair of a (cached) simulated session the pair is built by the real
``build_pair`` with the session's [gt] settings (optionally overridden), and compared with the
truth on the output grid (gt/truth_eval.py's yardstick). Each truth-valid pixel is put in one
bin (percent of the truth-valid pixels):

* ``no_match``: some full-resolution pixel under it has no match in the right view (left margin,
  rectification border, occlusion: truth_eval.right_view_unmatched); no stereo can give it a
  ground truth, so the mask SHOULD drop it;
* ``kept``: in the mask (split into error <= 2 px and bad-2; ``no_match_kept`` and
  ``no_match_kept_bad2`` count the no-match pixels the mask keeps anyway, and how many of them err);
* ``dropped_wrong`` / ``dropped_right``: matchable but dropped, where the same build with every
  disparity trusted has an error > 2 px (the mask was right to drop it) / <= 2 px (a correct
  disparity lost); ``dropped_unbuilt``: no value even with every disparity trusted (sampling, the
  resampling's edge and coverage rules).

Stereo outputs are cached (``--cache``) per pair, backend and stereo scale, so variants of the mask
cost seconds. Renders are shared with tools/bench_build_gt.py (same cache folder and names).

    .venv/bin/python tools/probe_gt_mask.py --seed 1 [--pairs 6] [--model shipped|sgbm|truth|CKPT]
        [--adapt] [--misalign-px P] [--set stereo_max_mpx=0 --set max_lr_px=1.5 ...] [--json OUT]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from dcdp_capture.config import GtConfig
from dcdp_capture.demo import simulated_session
from dcdp_capture.fsutil import atomic_write_json
from dcdp_capture.gt.build import load_geometry
from dcdp_capture.gt.pair import build_pair
from dcdp_capture.gt.truth_eval import TruthBackend, any_under, right_view_unmatched, sample_grid, true_inv_depth_on_grid
from dcdp_capture.session import Session
from dcdp_capture.sim import SimRigConfig


class CachedBackend:
    """A backend whose (disparity, confidence) per input pair are kept on disk."""

    def __init__(self, backend, folder: Path, tag: str):
        self.backend, self.folder, self.tag = backend, folder, tag
        self.lr_sigma_px = getattr(backend, "lr_sigma_px", None)

    def disparity(self, left, right, max_disp):
        key = hashlib.sha256(left.tobytes() + right.tobytes() + str(max_disp).encode()).hexdigest()[:20]
        path = self.folder / f"{self.tag}_{key}.npz"
        if path.exists():
            with np.load(path) as z:
                return z["d"], z["c"]
        d, c = self.backend.disparity(left, right, max_disp)
        self.folder.mkdir(parents=True, exist_ok=True)
        np.savez(path, d=d, c=c)
        return d, c


class TrustAll:
    """The same disparity with confidence 1 everywhere: what the build gives without any confidence test."""

    lr_sigma_px = 1.0

    def __init__(self, backend):
        self.backend = backend

    def disparity(self, left, right, max_disp):
        d, _ = self.backend.disparity(left, right, max_disp)
        return d, np.ones_like(d)


def with_gt(session: Session, overrides: dict[str, str]) -> Session:
    """The session with [gt] keys overridden in memory (session.toml is not touched)."""
    gt = session.config.gt

    def cast(k: str, v: str):  # bool("false") is True
        if isinstance(getattr(gt, k), bool):
            return v.lower() in ("1", "true", "yes")
        return type(getattr(gt, k))(v)

    typed = {k: cast(k, v) for k, v in overrides.items()}
    return session.with_config(dataclasses.replace(session.config, gt=dataclasses.replace(gt, **typed)))


def probe(session: Session, model: str, cache: Path, pairs: int | None, adapt: bool = False) -> dict:
    g = load_geometry(session)
    fb = g.f_rect_px * g.baseline_mm / 1000.0
    bins: dict[str, int] = {}
    add = lambda k, m: bins.__setitem__(k, bins.get(k, 0) + int(m.sum()))  # noqa: E731
    errs = []
    if model != "truth":  # one backend for every pair (loading and hashing the weights once)
        from dcdp_capture.gt.rectified import gt_backend

        stereo = gt_backend(session.config.gt, model)  # cached under its identity, not its file name
        if adapt:  # the network fine-tuned on this session's pairs first (gt/adapt.py; cached in the session)
            from dcdp_capture.gt.adapt import adapt_backend

            stereo, _ = adapt_backend(session, stereo, session.complete_pairs("scenes"), progress=lambda m: print(m, file=sys.stderr))
        tag = f"{session.root.name}_{hashlib.sha256(stereo.identity.encode()).hexdigest()[:12]}"
        cached = CachedBackend(stereo, cache / "stereo", tag)
    for pid in session.complete_pairs("scenes")[:pairs]:
        backend = TruthBackend(session, pid, g) if model == "truth" else cached
        built = build_pair(session, pid, g, backend, "exact")
        every = build_pair(session, pid, g, TrustAll(backend), "exact").sample
        grid = sample_grid(session, pid, g.image_size)
        inv_true, ok = true_inv_depth_on_grid(session, pid, g.image_size)
        margin, occluded = right_view_unmatched(session, pid, g)
        no_match = ok & (any_under(margin, grid) | any_under(occluded, grid))
        s = built.sample
        mask = ok & (s["mask"] > 0)
        err = fb * np.abs(s["inv_depth"] - inv_true)
        err_all = np.where(every["mask"] > 0, fb * np.abs(every["inv_depth"] - inv_true), np.nan)
        matchable = ok & ~no_match
        add("truth_valid", ok)
        add("no_match", no_match)
        add("no_match_margin", ok & any_under(margin, grid))
        add("no_match_kept", no_match & mask)
        add("no_match_kept_bad2", no_match & mask & (err > 2))
        add("kept", mask)
        add("kept_bad2", mask & (err > 2))
        add("kept_matchable", mask & matchable)
        dropped = matchable & ~mask
        add("dropped_wrong", dropped & (err_all > 2))
        add("dropped_right", dropped & (err_all <= 2))
        add("dropped_unbuilt", dropped & ~np.isfinite(err_all))
        errs.append(err[mask])
        print(f"probe: pair {pid}: kept {100 * mask.sum() / ok.sum():.1f} %, stereo scale {built.stereo.scale}", file=sys.stderr, flush=True)
    e = np.concatenate(errs)
    t = bins["truth_valid"]
    out = {k: round(100 * v / t, 2) for k, v in bins.items() if k != "truth_valid"}
    out["kept_of_matchable"] = round(100 * bins["kept_matchable"] / max(t - bins["no_match"], 1), 2)
    out.update(median_px=round(float(np.median(e)), 4), bad1_pct=round(float(100 * (e > 1).mean()), 2),
               bad2_pct=round(float(100 * (e > 2).mean()), 2), truth_valid_px=t)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="simulated session seed (the benchmark scores seed 0)")
    ap.add_argument("--size", default="1280x960")
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--model", default="shipped")
    ap.add_argument("--adapt", action="store_true", help="adapt the network to the session's pairs first ([adapt] defaults)")
    ap.add_argument("--misalign-px", type=float, default=0.0, help="scene pairs' rows off by this after calibration")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a [gt] key")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "dcdp_bench_build_gt")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    name = f"acc_{size[0]}x{size[1]}_p{args.pairs}_v{args.views}_s{args.seed}" + (f"_m{args.misalign_px:g}" if args.misalign_px else "")
    rig = SimRigConfig(size=size, seed=args.seed, k1=0.05, scene_misalign_px=args.misalign_px)
    # the same cached session as tools/bench_build_gt.py's (same name, same rig)
    session = simulated_session(args.cache / name, rig, args.pairs, args.views, gt=GtConfig(stereo_model="sgbm"),
                                progress=lambda m: print(f"probe: {m}", file=sys.stderr))
    session = with_gt(session, dict(kv.split("=", 1) for kv in args.set))
    out = {"session": session.root.name, "model": args.model, "gt": dataclasses.asdict(session.config.gt),
           "adapt": args.adapt, **probe(session, args.model, args.cache, args.pairs, adapt=args.adapt)}
    print(json.dumps(out, indent=2))
    if args.json:
        atomic_write_json(args.json, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
