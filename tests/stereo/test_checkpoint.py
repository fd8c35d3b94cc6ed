"""Saving and loading: every kind of file the loader accepts, and clear errors for the rest."""

from __future__ import annotations

import pytest
import torch

from dcdp_capture.errors import DcdpError
from dcdp_capture.stereo.checkpoint import load_model, save_checkpoint
from dcdp_capture.stereo.model import create_model

torch.set_num_threads(1)


def _out(model, x):
    with torch.no_grad():
        return model.eval()(x, x.flip(-1), all_iters=False)[-1]


def test_roundtrip_gives_the_same_network(tmp_path):
    torch.manual_seed(0)
    model = create_model("dcdp-stereo-xs")
    save_checkpoint(tmp_path / "m.pt", model, step=3)
    loaded = load_model(tmp_path / "m.pt")
    x = torch.rand(1, 3, 32, 48)
    assert loaded.cfg == model.cfg
    assert torch.equal(_out(model, x), _out(loaded, x))


def test_half_precision_file_loads_as_float32(tmp_path):
    model = create_model("dcdp-stereo-xs")
    save_checkpoint(tmp_path / "h.pt", model, half=True)
    assert (tmp_path / "h.pt").stat().st_size < 0.7 * sum(p.numel() * 4 for p in model.parameters()) + 200_000
    loaded = load_model(tmp_path / "h.pt")
    assert all(p.dtype == torch.float32 for p in loaded.parameters())


def test_bare_and_prefixed_state_dicts(tmp_path):
    model = create_model("dcdp-stereo-xs")
    torch.save({f"module.{k}": v for k, v in model.state_dict().items()}, tmp_path / "dp.pt")
    loaded = load_model(tmp_path / "dp.pt", variant="dcdp-stereo-xs")
    assert torch.equal(loaded.state_dict()["mask4.net.0.weight"], model.state_dict()["mask4.net.0.weight"])
    with pytest.raises(DcdpError, match="does not fit"):
        load_model(tmp_path / "dp.pt", variant="dcdp-stereo-s")


def test_bad_files_fail_clearly(tmp_path):
    with pytest.raises(DcdpError, match="not found"):
        load_model(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(DcdpError, match="not a readable PyTorch checkpoint"):
        load_model(tmp_path / "junk.pt")
    torch.save({"format": "something-else", "x": 1}, tmp_path / "other.pt")
    with pytest.raises(DcdpError, match="not a dcdp stereo checkpoint"):
        load_model(tmp_path / "other.pt")


def test_checkpoints_from_before_the_half_level_load_without_it(tmp_path):
    model = create_model("dcdp-stereo-xs")
    save_checkpoint(tmp_path / "old.pt", model)
    record = torch.load(tmp_path / "old.pt", weights_only=True)
    for key in ("iters2", "feat2", "hidden2", "motion2", "local2_rx", "local2_ry"):
        del record["config"][key]  # what a file written before the 1/2 level holds
    torch.save(record, tmp_path / "old.pt")
    loaded = load_model(tmp_path / "old.pt")
    assert loaded.cfg.iters2 == 0 and not hasattr(loaded, "update2")


def test_init_from_refuses_another_layout(tmp_path):
    from dcdp_capture.stereo.checkpoint import init_from

    save_checkpoint(tmp_path / "s2.pt", create_model("dcdp-stereo-xs2"))
    with pytest.raises(DcdpError, match="does not fit the 'dcdp-stereo-xs' network"):
        init_from(create_model("dcdp-stereo-xs"), tmp_path / "s2.pt")  # the 1/2 level would be dropped
