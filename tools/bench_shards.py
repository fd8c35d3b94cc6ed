"""Shard storage: file size vs random-crop read speed for chunk sizes and compression filters.

Sample content is real: the Pixel 4 DP views of ../shared/data/pixel4_dp (2016x1512 uint16), its
all-in-focus image as RGB and its defocus map as inverse depth, upsampled to the DP grid, so
compression ratios are those of real sensor data (noise included).

    python tools/bench_shards.py [--samples 6] [--reads 200] [--rounds 3] [--crop 256x192] [--out docs/shards_bench.md]
    python tools/bench_shards.py --integrity [--samples 6] [--reads 300] [--rounds 3]

Reads: random crops of all arrays of a random sample, in one process (a DataLoader worker's job).
``--integrity``: the default layout with and without the per-chunk Fletcher-32 checksums (crop reads
and writes), and the full SHA-256 check of ``checksum_problems`` (what ``shards verify`` and build-gt's
reuse test cost), in seconds per sample.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from dcdp_capture.imageio import read_image
from dcdp_capture.shards import ShardReader, ShardWriter, checksum_problems

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "pixel4_dp"
ATTRS = {"source": "bench", "K": np.eye(3), "provenance": {"command": " ".join(sys.argv)}, "dp_axis": "y", "dp_sign": 1,
         "dp_black_level": 1024, "dp_white_level": 16383}


def real_samples(n: int) -> list[dict[str, np.ndarray]]:
    scenes = sorted(p.name.split("_")[0] for p in DATA.glob("*_left.png"))
    out = []
    for k in range(n):
        sid = scenes[k % len(scenes)]
        dl, dr = read_image(DATA / f"{sid}_left.png"), read_image(DATA / f"{sid}_right.png")
        h, w = dl.shape
        aif = read_image(DATA / "gt_all_in_focus_im" / f"{sid}_gt.png")
        grey = cv2.resize((aif / 257).astype(np.uint8), (w, h), interpolation=cv2.INTER_LINEAR)
        defocus = cv2.resize(read_image(DATA / "gt_defocus_map" / f"{sid}_gt.png"), (w, h), interpolation=cv2.INTER_NEAREST)
        inv = (defocus.astype(np.float32) / 64.0 + 0.2).astype(np.float32)
        mask = (defocus > 0).astype(np.uint8)
        out.append({"rgb": np.repeat(grey[..., None], 3, axis=2), "dp_left": dl, "dp_right": dr, "disparity": inv * 40,
                    "inv_depth": np.where(mask > 0, inv, 0).astype(np.float32), "mask": mask,
                    "confidence": mask.astype(np.float16)})
    return out


def measure(samples, chunk: int, compression, reads: int, crop: tuple[int, int], folder: Path, rounds: int = 1,
            fletcher32: bool = True) -> dict:
    path = folder / f"c{chunk}_{compression[0] if compression else 'none'}{compression[1] if compression else ''}_f{int(fletcher32)}.h5"
    h, w = samples[0]["mask"].shape
    t0 = time.perf_counter()
    with ShardWriter(path, "rgbdpd", (h, w), ATTRS, optional=("disparity", "confidence"), chunk_hw=(chunk, chunk), compression=compression,
                     fletcher32=fletcher32) as wr:
        for i, s in enumerate(samples):
            wr.add(s, f"{i:04d}")
    write_s = time.perf_counter() - t0
    ch, cw = crop
    best_wall, best_cpu = float("inf"), float("inf")
    with ShardReader(path) as r:
        r.read(0, window=(0, 0, ch, cw))  # open + warm
        for k in range(rounds):  # the best of several rounds: the machine may be shared
            rng = np.random.default_rng(k)
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(reads):
                i = int(rng.integers(len(samples)))
                r.read(i, window=(int(rng.integers(0, h - ch)), int(rng.integers(0, w - cw)), ch, cw))
            best_wall = min(best_wall, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
    t0 = time.perf_counter()
    problems = checksum_problems(path)
    verify_s = time.perf_counter() - t0
    assert not problems, problems
    if not compression:
        comp_name = "none"
    else:
        comp_name = compression[0] if compression[1] is None else f"{compression[0]}-{compression[1]}"
    return {"fletcher32": fletcher32, "verify_s_per_sample": verify_s / len(samples), "chunk": chunk, "compression": comp_name,
            "mb_per_sample": path.stat().st_size / 1e6 / len(samples), "crops_per_s": reads / best_wall,
            "crops_per_cpu_s": reads / max(best_cpu, 1e-9), "write_s_per_sample": write_s / len(samples)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--reads", type=int, default=200)
    ap.add_argument("--crop", default="256x192")
    ap.add_argument("--rounds", type=int, default=3, help="read rounds per layout; the best counts (shared machines)")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--integrity", action="store_true", help="the cost of the checksums (module docstring)")
    args = ap.parse_args()
    cw, ch = (int(v) for v in args.crop.split("x"))
    samples = real_samples(args.samples)
    raw_mb = sum(a.nbytes for a in samples[0].values()) / 1e6
    if args.integrity:
        return integrity(samples, args, (ch, cw), raw_mb)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for chunk, comp in itertools.product((64, 128, 256), (None, ("lzf", None), ("gzip", 1), ("gzip", 4))):
            rows.append(measure(samples, chunk, comp, args.reads, (ch, cw), Path(tmp), args.rounds))
            r = rows[-1]
            print(f"chunk {r['chunk']:4d} {r['compression']:<7} {r['mb_per_sample']:6.2f} MB/sample  {r['crops_per_s']:7.1f} crops/s  "
                  f"{r['crops_per_cpu_s']:7.1f} crops/CPU-s  "
                  f"write {r['write_s_per_sample']:.2f} s/sample", file=sys.stderr)
    h, w = samples[0]["mask"].shape
    lines = [f"Samples of {w}x{h} (real Pixel 4 DP data, all arrays; {raw_mb:.1f} MB uncompressed each), "
             f"random {cw}x{ch} crops of every array, one process, best of {args.rounds} rounds of {args.reads}.", "",
             "| chunk | compression | MB / sample | crops / s | crops / CPU-s | write s / sample |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['chunk']} | {r['compression']} | {r['mb_per_sample']:.2f} | {r['crops_per_s']:.0f} | {r['crops_per_cpu_s']:.0f} "
              f"| {r['write_s_per_sample']:.2f} |" for r in rows]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        command = f"python tools/bench_shards.py --samples {args.samples} --reads {args.reads} --rounds {args.rounds} --crop {args.crop}"
        args.out.write_text(f"Command: `{command}`\n\n" + text)
    return 0


def integrity(samples, args, crop_hw, raw_mb: float) -> int:
    """The default layout with and without Fletcher-32, alternated over rounds (a shared machine)."""
    from dcdp_capture.shards.writer import DEFAULT_CHUNK_HW, DEFAULT_COMPRESSION

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for fletcher in (False, True):
            rows.append(measure(samples, DEFAULT_CHUNK_HW[0], DEFAULT_COMPRESSION, args.reads, crop_hw, Path(tmp), args.rounds, fletcher))
    h, w = samples[0]["mask"].shape
    lines = [f"Samples of {w}x{h} (real Pixel 4 DP data, all arrays; {raw_mb:.1f} MB uncompressed each), chunk "
             f"{DEFAULT_CHUNK_HW[0]}, {DEFAULT_COMPRESSION[0]}-{DEFAULT_COMPRESSION[1]}, random {crop_hw[1]}x{crop_hw[0]} crops, best of "
             f"{args.rounds} rounds of {args.reads}.", "",
             "| Fletcher-32 | MB / sample | crops / s | crops / CPU-s | write s / sample | full SHA-256 check s / sample |", "|---|---|---|---|---|---|"]
    lines += [f"| {'yes' if r['fletcher32'] else 'no'} | {r['mb_per_sample']:.2f} | {r['crops_per_s']:.0f} | {r['crops_per_cpu_s']:.0f} | "
              f"{r['write_s_per_sample']:.2f} | {r['verify_s_per_sample']:.2f} |" for r in rows]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
