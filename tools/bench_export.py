"""ONNX export of DiFuse-Net: agreement with torch at several sizes and CPU latency (onnxruntime vs torch).

Exports a checkpoint (or, without one, a freshly initialised model of ``--model``) with
``dcdp_capture.difuse.export.export_onnx``, then at each ``--sizes`` WxH runs the file with
onnxruntime and the checkpoint with torch on the same random inputs: max |difference| and the
median latency of ``--repeat`` runs, both on ``--threads`` threads. Writes OUT/table.md and OUT/result.json.

    OMP_NUM_THREADS=1 .venv/bin/python tools/bench_export.py --model difuse --out /tmp/dcdp_bench/export
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import torch

from dcdp_capture.difuse.checkpoint import load_checkpoint, save_checkpoint
from dcdp_capture.difuse.export import OnnxGraph, example_inputs, export_onnx
from dcdp_capture.difuse.model import create_model


def _median_s(fn, repeat: int) -> float:
    fn()  # warm-up (allocations, onnxruntime's first-run planning)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", type=Path)
    ap.add_argument("--model", default="difuse")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--sizes", nargs="+", default=["128x96", "101x77", "320x240", "333x250"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    import onnxruntime as ort

    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    ckpt = args.checkpoint
    if ckpt is None:
        torch.manual_seed(0)
        ckpt = args.out / f"{args.model}_init.pt"
        save_checkpoint(ckpt, create_model(args.model).eval(), args.model)
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes]  # (w, h)
    info = export_onnx(ckpt, args.out / "model.onnx", size_hw=(sizes[0][1], sizes[0][0]), force=True, progress=print)
    model, _ = load_checkpoint(ckpt)
    graph = OnnxGraph(model).eval()
    options = ort.SessionOptions()
    options.intra_op_num_threads = args.threads
    session = ort.InferenceSession(str(args.out / "model.onnx"), options, providers=["CPUExecutionProvider"])
    rows = []
    for w, h in sizes:
        x = example_inputs(graph.input_names, (h, w), seed=7)
        feed = {n: t.numpy() for n, t in zip(graph.input_names, x)}
        with torch.no_grad():
            want = graph(*x).numpy()
            t_torch = _median_s(lambda: graph(*x), args.repeat)
        got = session.run(None, feed)[0]
        t_ort = _median_s(lambda: session.run(None, feed), args.repeat)
        rows.append({"size": f"{w}x{h}", "max_abs_diff": float(np.abs(got - want).max()), "torch_ms": 1e3 * t_torch, "onnxruntime_ms": 1e3 * t_ort})
    command = "OMP_NUM_THREADS=1 .venv/bin/python tools/bench_export.py " + shlex.join(sys.argv[1:])
    lines = ["| size (WxH) | max abs diff | torch (ms) | onnxruntime (ms) |", "|---|---|---|---|"]
    lines += [f"| {r['size']} | {r['max_abs_diff']:.1e} | {r['torch_ms']:.0f} | {r['onnxruntime_ms']:.0f} |" for r in rows]
    text = "\n".join(lines) + (f"\n\nModel {info['model']}, opset {info['opset']}, {info['bytes'] / 1e6:.1f} MB, exported in "
                               f"{info['export_seconds']:.0f} s; {args.threads} thread(s), median of {args.repeat} runs.\n\nCommand: `{command}`\n")
    (args.out / "table.md").write_text(text)
    (args.out / "result.json").write_text(json.dumps({"rows": rows, "export": info, "command": command}, indent=2, default=str))
    print(text)


if __name__ == "__main__":
    main()
