"""`dcdp annotate` on a 12 MP pair: how long the server takes to render a pair's layers, and to
load and save a mask (working copy at --max-side, upsampled exactly to full resolution).

    python tools/bench_annotate.py [--size 4000x3000] [--max-side 1600] [--rounds 3]

The pair is synthetic: a textured photo with noise (the slow case for the 12 MP PNG decode), a DP
pair at half resolution, a built sample with the usual 40 px crop and smooth disparity.
Figures go into docs/annotate.md by hand, with the command line and the machine's load.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from dcdp_capture.annotate import store
from dcdp_capture.annotate.views import render_pair
from dcdp_capture.config import BoardConfig, SessionConfig
from dcdp_capture.imageio import write_image
from dcdp_capture.session import Session


def make_pair(root: Path, size: tuple[int, int]) -> Session:
    w, h = size
    rng = np.random.default_rng(0)
    session = Session.create(root / "bench", SessionConfig(board=BoardConfig(cols=9, rows=6, square_mm=25.0)))
    small = rng.integers(0, 255, (h // 8, w // 8, 3), dtype=np.uint8)
    left = np.clip(cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC).astype(np.int16)
                   + rng.integers(-12, 12, (h, w, 3)), 0, 255).astype(np.uint8)
    with session.update_manifest() as m:
        for side in ("left", "right"):
            write_image(session.image_path("scenes", side, "0001"), left)
            dp = (cv2.resize(left[..., 1], (w // 2, h // 2), interpolation=cv2.INTER_AREA).astype(np.uint16) * 50 + 1024)
            write_image(session.dp_path("0001", side), dp)
        m.add_pair("scenes", "0001", {"left": "scenes/left/0001.png", "right": "scenes/right/0001.png"}, source="bench")
    crop = 20  # 40 px at s_dp = 0.5
    hw = (h // 2 - 2 * crop, w // 2 - 2 * crop)
    (session.pairs_dir).mkdir(parents=True, exist_ok=True)
    def smooth() -> np.ndarray:  # ground truth is piecewise smooth, not noise
        return cv2.resize(rng.random((hw[0] // 64, hw[1] // 64), np.float32), hw[::-1], interpolation=cv2.INTER_CUBIC)

    np.savez(session.pairs_dir / "0001.npz", crop_dp=crop, sample_disparity=np.round(smooth() * 40, 1),
             sample_mask=(smooth() > 0.3).astype(np.uint8), sample_confidence=np.clip(smooth(), 0, 1).astype(np.float16))
    return session


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="4000x3000")
    ap.add_argument("--max-side", type=int, default=1600)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        session = make_pair(Path(tmp), size)
        render, load, save = [], [], []
        for n in range(args.rounds):
            t0 = time.perf_counter()
            view = render_pair(session, "0001", args.max_side)
            render.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            work, etag = store.load_work_mask(session, "0001", view.grid)
            load.append(time.perf_counter() - t0)
            work[100 + 50 * n: 140 + 50 * n, 200:900] = True  # a stroke
            t0 = time.perf_counter()
            store.save_work_mask(session, "0001", view.grid, work, etag)
            save.append(time.perf_counter() - t0)
        g = view.grid
        layer_kb = {k: round(len(v[0]) / 1024) for k, v in view.images.items()}
        print(f"pair {size[0]}x{size[1]}, working copy {g.w}x{g.h} (k = {g.k}), {args.rounds} rounds, median:")
        print(f"  render all layers   {np.median(render):.2f} s   (KiB: {layer_kb})")
        print(f"  load working mask   {np.median(load) * 1000:.0f} ms   ({g.w * g.h / 1e6:.2f} MB to the page)")
        print(f"  save (exact x{g.k} upsampling, atomic PNG) {np.median(save) * 1000:.0f} ms")


if __name__ == "__main__":
    main()
