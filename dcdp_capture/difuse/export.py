"""``dcdp export``: a trained checkpoint -> one self-contained ONNX file with dynamic height and width.

The graph is traced by ``torch.export`` (the dynamo ONNX exporter) with symbolic H and W: the
'SAME' padding (blocks.py) and WBiPAM's window padding (wbipam.py) are written so that they stay
expressions of H and W, so one file serves every size, including sizes that the WBiPAM window or
the encoder strides do not divide. (The legacy TorchScript exporter, ``dynamo=False``, is not used:
on the DP-only net its output differed from torch by ~0.4 at every size tried, docs/export.md.)

The exported function is the network in eval mode, full-resolution prediction only:

    inputs  (the variant's, of): rgb (1, 3, H, W), dp_left (1, 1, H, W), dp_right (1, 1, H, W),
            float32 in [0, 1] (the DP views as (raw − black) / (white − black), clipped at 0)
    output  inv_depth (1, 1, H, W) float32 in (0, 1): relative inverse depth (affine-invariant)

Before the file is written the ONNX graph is run with onnxruntime at two sizes (the example
size and one that the window does not divide) and compared with torch; a difference above
``TOLERANCE`` is an error and nothing is written. The file carries its provenance, the DP
normalisation and the checkpoint's SHA-256 in ONNX ``metadata_props``; re-running with the same
checkpoint and opset skips the export (``force`` redoes it).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ..errors import DcdpError
from ..fsutil import atomic_write_bytes, provenance
from ..progress import Say

OPSET = 18
TOLERANCE = 1e-4  # max |onnxruntime − torch| on outputs in (0, 1)
INPUT_CHANNELS = {"rgb": 3, "dp_left": 1, "dp_right": 1}
EXTRA = "export"  # pyproject optional-dependencies extra that holds onnx, onnxruntime, onnxscript


def require_export_packages() -> None:
    """Fail in one sentence, naming the extra, when the optional ONNX packages are missing."""
    for name in ("onnx", "onnxscript", "onnxruntime"):
        try:
            __import__(name)
        except ImportError:
            raise DcdpError(f"ONNX export needs the optional package '{name}'; install it with: pip install 'dcdp-capture[{EXTRA}]'.") from None


class OnnxGraph(nn.Module):
    """The network as exported: named image inputs in the variant's order -> full-resolution prediction."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model
        self.input_names = tuple(getattr(model, "inputs", ("rgb", "dp_left", "dp_right")))

    def forward(self, *images: torch.Tensor) -> torch.Tensor:
        named = dict(zip(self.input_names, images))
        return self.model(named.get("rgb"), named.get("dp_left"), named.get("dp_right"))[0]


def example_inputs(names: tuple[str, ...], hw: tuple[int, int], seed: int = 0) -> tuple[torch.Tensor, ...]:
    """Random inputs in [0, 1]: (1, C, H, W) float32 for each input name."""
    g = torch.Generator().manual_seed(seed)
    return tuple(torch.rand(1, INPUT_CHANNELS[n], *hw, generator=g) for n in names)


def check_sizes(model: nn.Module, hw: tuple[int, int]) -> list[tuple[int, int]]:
    """The example size and a second one (about 3/4 of it) that the WBiPAM window divides in neither axis."""
    k = int(getattr(model.config, "window", 1))
    h2, w2 = hw[0] * 3 // 4 + 5, hw[1] * 3 // 4 + 5
    if k > 1:
        h2, w2 = h2 + (h2 % k == 0), w2 + (w2 % k == 0)
    return [hw, (h2, w2)]


def _rename_dims(proto, names: tuple[str, ...]) -> None:
    """Symbolic dims of the first input's H and W (torch.export calls them s0, s1, ...) -> height, width."""
    dims = proto.graph.input[0].type.tensor_type.shape.dim
    rename = {dims[2].dim_param: "height", dims[3].dim_param: "width"}
    for vi in [*proto.graph.input, *proto.graph.output, *proto.graph.value_info]:
        for d in vi.type.tensor_type.shape.dim:
            if d.dim_param in rename:
                d.dim_param = rename[d.dim_param]


def _to_onnx(graph: OnnxGraph, hw: tuple[int, int], opset: int):
    """torch.export with dynamic H, W -> onnx.ModelProto (weights inside, one file)."""
    from torch.export import Dim

    args = example_inputs(graph.input_names, hw)
    dynamic = tuple({2: Dim.AUTO, 3: Dim.AUTO} for _ in args)
    # the exporter prints its steps, warns about decompositions and logs that torchvision's ops are
    # absent: keep stdout for --json and stderr for our progress
    log = logging.getLogger("torch.onnx")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            program = torch.onnx.export(graph, args, dynamo=True, input_names=list(graph.input_names), output_names=["inv_depth"],
                                        dynamic_shapes=(dynamic,), opset_version=opset, external_data=False, verbose=False)
    finally:
        log.setLevel(level)
    proto = program.model_proto
    _rename_dims(proto, graph.input_names)
    return proto


def max_difference(onnx_bytes: bytes, graph: OnnxGraph, sizes: list[tuple[int, int]], seed: int = 1) -> dict[str, float]:
    """max |onnxruntime − torch| of the prediction at each (H, W), keyed 'WxH'."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = max(1, torch.get_num_threads())
    session = ort.InferenceSession(onnx_bytes, options, providers=["CPUExecutionProvider"])
    out = {}
    for h, w in sizes:
        x = example_inputs(graph.input_names, (h, w), seed)
        with torch.no_grad():
            want = graph(*x).numpy()
        got = session.run(None, {n: t.numpy() for n, t in zip(graph.input_names, x)})[0]
        if got.shape != want.shape:
            raise DcdpError(f"the ONNX graph returned {got.shape} at {w}x{h}, torch {want.shape}; the export is not shape-dynamic.")
        out[f"{w}x{h}"] = float(np.abs(got - want).max())
    return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def read_metadata(onnx_path: Path) -> dict[str, str]:
    """The dcdp metadata_props of an exported file ({} if it is not one)."""
    import onnx

    try:
        proto = onnx.load(str(onnx_path), load_external_data=False)
    except Exception:  # noqa: BLE001 - any unreadable file just means "export again"
        return {}
    return {p.key: p.value for p in proto.metadata_props}


def export_onnx(checkpoint: Path, onnx_path: Path, size_hw: tuple[int, int] = (96, 128), opset: int = OPSET,
                verify: bool = True, force: bool = False, progress: Say | None = None) -> dict[str, Any]:
    """Export ``checkpoint`` to ``onnx_path``; returns names, shapes, the check's max differences, timings."""
    from .checkpoint import load_checkpoint

    say = progress or (lambda _m: None)
    require_export_packages()
    import onnx

    digest = _sha256(checkpoint)
    if onnx_path.exists() and not force:
        meta = read_metadata(onnx_path)
        done = json.loads(meta.get("summary", "{}"))
        # the same checkpoint and opset, and checked if a check is asked for
        if meta.get("checkpoint_sha256") == digest and meta.get("opset") == str(opset) and (not verify or "max_abs_diff" in done):
            say(f"{onnx_path} is already the export of {checkpoint} (opset {opset}); --force redoes it")
            return {**done, "onnx": str(onnx_path), "skipped": True}
    model, record = load_checkpoint(checkpoint, "cpu")
    graph = OnnxGraph(model).eval()
    t0 = time.perf_counter()
    say(f"exporting {record['model_name']} from {checkpoint} (traced at {size_hw[1]}x{size_hw[0]}, opset {opset})")
    try:
        proto = _to_onnx(graph, size_hw, opset)
    except Exception as exc:  # torch.export's errors are long; the first line names the failing op
        raise DcdpError(f"torch could not export {checkpoint} to ONNX at {size_hw[1]}x{size_hw[0]} "
                        f"({type(exc).__name__}: {str(exc).strip().splitlines()[0][:200]}).") from None
    export_s = time.perf_counter() - t0
    dp = record.get("dp", {})
    summary = {
        "model": record["model_name"], "opset": opset, "checkpoint": str(checkpoint),
        "inputs": [{"name": n, "shape": [1, INPUT_CHANNELS[n], "height", "width"], "dtype": "float32"} for n in graph.input_names],
        "outputs": [{"name": "inv_depth", "shape": [1, 1, "height", "width"], "dtype": "float32"}],
        "dp_normalisation": {"black_level": dp.get("dp_black_level"), "white_level": dp.get("dp_white_level"),
                             "dp_axis": dp.get("dp_axis"), "dp_sign": dp.get("dp_sign")},
        "export_seconds": round(export_s, 2),
    }
    if verify:
        sizes = check_sizes(model, size_hw)
        diffs = max_difference(proto.SerializeToString(), graph, sizes)
        summary["max_abs_diff"] = diffs
        say("onnxruntime vs torch, max |difference|: " + ", ".join(f"{k} {v:.2e}" for k, v in diffs.items()))
        worst = max(diffs, key=diffs.get)
        if not diffs[worst] < TOLERANCE:
            raise DcdpError(f"the ONNX graph differs from torch by {diffs[worst]:.2e} at {worst} (tolerance {TOLERANCE:g}); "
                            f"{onnx_path} was not written.")
    meta = {"dcdp_model": record["model_name"], "checkpoint_sha256": digest, "opset": str(opset),
            "model_config": json.dumps({k: v for k, v in record["model_config"].items()}, default=list),
            "summary": json.dumps(summary), "provenance": json.dumps(provenance(), default=str)}
    for key, value in meta.items():
        proto.metadata_props.add(key=key, value=value)
    onnx.checker.check_model(proto)
    data = proto.SerializeToString()
    atomic_write_bytes(onnx_path, data)
    say(f"wrote {onnx_path} ({len(data) / 1e6:.1f} MB) in {time.perf_counter() - t0:.1f} s")
    return {**summary, "onnx": str(onnx_path), "bytes": len(data), "skipped": False}
