"""`dcdp export CKPT --onnx MODEL.onnx` through the CLI: one real export, checked again here."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dcdp_capture.difuse.checkpoint import load_checkpoint, save_checkpoint
from dcdp_capture.difuse.model import create_model

onnx = pytest.importorskip("onnx", reason="the [export] extra is not installed")
ort = pytest.importorskip("onnxruntime", reason="the [export] extra is not installed")


def dp_checkpoint(path, window: int = 8):
    """A DP-only net whose BatchNorm running statistics are not the defaults (eval mode uses them)."""
    torch.manual_seed(0)
    model = create_model("dp", window=window).train()
    with torch.no_grad():
        for _ in range(3):
            x = torch.rand(2, 1, 40, 56)
            model(None, x, torch.roll(x, 1, dims=-2))
    save_checkpoint(path, model.eval(), "dp", dp={"dp_axis": "y", "dp_sign": 1, "dp_black_level": 1024, "dp_white_level": 16383})
    return path


def test_export_matches_torch_at_sizes_the_window_does_not_divide(run_cli, tmp_path):
    torch.set_num_threads(1)
    ckpt = dp_checkpoint(tmp_path / "dp.pt")
    out = tmp_path / "dp.onnx"
    result = run_cli("export", ckpt, "--onnx", out, "--size", "64x48", "--json")
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    # the CLI's own check: the trace size and 53x41 (neither side a multiple of the window, 8)
    assert set(info["max_abs_diff"]) == {"64x48", "53x41"} and max(info["max_abs_diff"].values()) < 1e-4
    assert "onnxruntime vs torch" in result.stderr
    assert [i["name"] for i in info["inputs"]] == ["dp_left", "dp_right"] and info["dp_normalisation"]["white_level"] == 16383

    # an independent check, at a third size, with the file as a device would load it
    proto = onnx.load(str(out))
    dims = [[d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim] for i in proto.graph.input]
    assert dims == [[1, 1, "height", "width"]] * 2
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["dcdp_model"] == "dp" and len(meta["checkpoint_sha256"]) == 64
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    model, _ = load_checkpoint(ckpt)
    g = torch.Generator().manual_seed(5)
    left, right = torch.rand(1, 1, 45, 70, generator=g), torch.rand(1, 1, 45, 70, generator=g)
    got = session.run(["inv_depth"], {"dp_left": left.numpy(), "dp_right": right.numpy()})[0]
    with torch.no_grad():
        want = model(None, left, right)[0].numpy()
    assert got.shape == (1, 1, 45, 70) and np.abs(got - want).max() < 1e-4

    # re-running skips the finished export; --force redoes it (not run here: it costs a full export)
    again = run_cli("export", ckpt, "--onnx", out, "--json")
    assert again.exit_code == 0 and json.loads(again.stdout)["skipped"] is True and "already the export" in again.stderr


def test_not_a_checkpoint_is_exit_2(run_cli, tmp_path):
    (tmp_path / "x.pt").write_bytes(b"junk")
    result = run_cli("export", tmp_path / "x.pt", "--onnx", tmp_path / "x.onnx")
    assert result.exit_code == 2 and "not a dcdp DiFuse checkpoint" in result.stderr and not (tmp_path / "x.onnx").exists()
