"""export.py: the check sizes, the missing-extra error, and (slow) the full DiFuse-Net through ONNX."""

from __future__ import annotations

import sys

import pytest
import torch

from dcdp_capture.difuse.checkpoint import save_checkpoint
from dcdp_capture.difuse.export import TOLERANCE, check_sizes, export_onnx, require_export_packages
from dcdp_capture.difuse.model import create_model
from dcdp_capture.errors import DcdpError


@pytest.mark.parametrize("window", [4, 8, 16])
def test_second_check_size_is_not_a_multiple_of_the_window(window):
    model = create_model("dp", window=window)
    first, second = check_sizes(model, (96, 128))
    assert first == (96, 128) and second != first
    assert second[0] % window and second[1] % window


def test_missing_onnxruntime_names_the_extra(monkeypatch, run_cli, tmp_path):
    # the packages are installed here: hide one from the import system, as on a machine without the extra
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(DcdpError, match=r"pip install 'dcdp-capture\[export\]'"):
        require_export_packages()
    ckpt = tmp_path / "m.pt"
    save_checkpoint(ckpt, create_model("dp"), "dp")
    result = run_cli("export", ckpt, "--onnx", tmp_path / "m.onnx")
    assert result.exit_code == 2 and "optional package 'onnxruntime'" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_paper_difuse_net_exports_with_dynamic_sizes(tmp_path):
    # the full network (9.9 M parameters, EfficientNet-Lite3 'SAME' padding, WBiPAM, fusion):
    # traced at 128x96, checked at 128x96 and 101x77 (odd, not multiples of 8 or 64)
    pytest.importorskip("onnxruntime")
    torch.set_num_threads(2)
    torch.manual_seed(0)
    ckpt = tmp_path / "difuse.pt"
    save_checkpoint(ckpt, create_model("difuse").eval(), "difuse")
    info = export_onnx(ckpt, tmp_path / "difuse.onnx", size_hw=(96, 128))
    assert set(info["max_abs_diff"]) == {"128x96", "101x77"}
    assert max(info["max_abs_diff"].values()) < TOLERANCE
    assert [i["name"] for i in info["inputs"]] == ["rgb", "dp_left", "dp_right"]
