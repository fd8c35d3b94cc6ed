"""`dcdp disparity` and `dcdp stereo train|synth` end to end on tiny inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from dcdp_capture.imageio import read_image, write_image
from dcdp_capture.stereo.checkpoint import save_checkpoint
from dcdp_capture.stereo.model import create_model
from dcdp_capture.stereo.synth import render_pair

torch.set_num_threads(1)


def _pair_files(tmp_path):
    p = render_pair(1, "planes", (96, 64), supersample=1, texel_size=64)
    write_image(tmp_path / "l.png", p.left)
    write_image(tmp_path / "r.png", p.right)
    return tmp_path / "l.png", tmp_path / "r.png"


def test_disparity_sgbm_outputs(tmp_path, run_cli):
    left, right = _pair_files(tmp_path)
    out = tmp_path / "d.npy"
    res = run_cli("disparity", left, right, "--out", out, "--stereo-model", "sgbm", "--max-disp", 48,
                  "--png", tmp_path / "d.png", "--confidence", tmp_path / "c.npy", "--json")
    assert res.exit_code == 0, res.output
    d, c = np.load(out), np.load(tmp_path / "c.npy")
    assert d.shape == (64, 96) and d.dtype == np.float32 and np.isfinite(d).all() and (d >= 0).all()
    assert c.shape == (64, 96) and 0 <= c.min() and c.max() <= 1
    assert (tmp_path / "d.png").stat().st_size > 0
    info = json.loads((tmp_path / "d.npy.json").read_text())
    assert info["model"] == "sgbm" and "provenance" in info
    again = run_cli("disparity", left, right, "--out", out, "--model", "sgbm", "--png", tmp_path / "d.png",
                    "--confidence", tmp_path / "c.npy")
    assert again.exit_code == 0 and "skipped" in again.stderr


def test_disparity_with_a_checkpoint(tmp_path, run_cli):
    left, right = _pair_files(tmp_path)
    save_checkpoint(tmp_path / "m.pt", create_model("dcdp-stereo-xs"))
    res = run_cli("disparity", left, right, "--out", tmp_path / "n.npy", "--model", tmp_path / "m.pt", "--max-disp", 48)
    assert res.exit_code == 0, res.output
    assert np.load(tmp_path / "n.npy").shape == (64, 96)


def test_disparity_with_the_shipped_network(tmp_path, run_cli):
    left, right = _pair_files(tmp_path)
    res = run_cli("disparity", left, right, "--out", tmp_path / "x.npy", "--max-disp", 48, "--model", "shipped")
    assert res.exit_code == 0, res.output
    d = np.load(tmp_path / "x.npy")
    assert d.shape == (64, 96) and d.dtype == np.float32 and np.isfinite(d).all()


def test_disparity_iters_reach_the_network(tmp_path, run_cli):
    from dcdp_capture.config import GtConfig
    from dcdp_capture.gt.rectified import gt_backend

    left, right = _pair_files(tmp_path)
    outs = {}
    for iters in ((2, 2, 2), (2, 2, 0)):
        text = ",".join(map(str, iters))
        res = run_cli("disparity", left, right, "--out", tmp_path / f"{text}.npy", "--max-disp", 48, "--iters", text, "--json")
        assert res.exit_code == 0, res.output
        info = json.loads(res.stdout)
        assert info["iters"] == list(iters) and info["model"].startswith("fused(")  # the default backend's network
        outs[iters] = np.load(tmp_path / f"{text}.npy")
        expected, _ = gt_backend(GtConfig(), iters=iters).disparity(read_image(left), read_image(right), 48)  # [gt] checks
        np.testing.assert_array_equal(outs[iters], expected)
    assert np.abs(outs[(2, 2, 2)] - outs[(2, 2, 0)]).max() > 0.01  # trained: its 1/2 level changes the answer
    res = run_cli("disparity", left, right, "--out", tmp_path / "s.npy", "--model", "sgbm", "--iters", "8,4")
    assert res.exit_code == 2 and "applies to the network" in res.output
    res = run_cli("disparity", left, right, "--out", tmp_path / "s.npy", "--iters", "8")
    assert res.exit_code == 2 and "two or three counts" in res.output


def test_disparity_flip_check_reaches_the_network(tmp_path, run_cli):
    import dataclasses

    from dcdp_capture.config import GtConfig
    from dcdp_capture.gt.rectified import gt_backend

    left, right = _pair_files(tmp_path)
    for flag, flip in (("--flip-check", True), ("--no-flip-check", False)):
        res = run_cli("disparity", left, right, "--out", tmp_path / f"{flip}.npy", "--max-disp", 48, flag, "--json")
        assert res.exit_code == 0, res.output
        assert json.loads(res.stdout)["flip_check"] is flip
        backend = gt_backend(dataclasses.replace(GtConfig(), flip_check=flip))
        assert json.loads(res.stdout)["identity"] == backend.identity
        expected, _ = backend.disparity(read_image(left), read_image(right), 48)
        np.testing.assert_array_equal(np.load(tmp_path / f"{flip}.npy"), expected)
    res = run_cli("disparity", left, right, "--out", tmp_path / "s.npy", "--model", "sgbm", "--flip-check")
    assert res.exit_code == 2 and "applies to the network" in res.output


def test_disparity_user_errors(tmp_path, run_cli):
    left, right = _pair_files(tmp_path)
    res = run_cli("disparity", tmp_path / "missing.png", right, "--out", tmp_path / "x.npy", "--model", "sgbm")
    assert res.exit_code == 2 and "no such file" in res.output
    write_image(tmp_path / "small.png", np.zeros((10, 10, 3), np.uint8))
    res = run_cli("disparity", left, tmp_path / "small.png", "--out", tmp_path / "x.npy", "--model", "sgbm")
    assert res.exit_code == 2 and "differ in size" in res.output
    res = run_cli("disparity", left, right, "--out", tmp_path / "x.npy", "--model", tmp_path / "nope.pt")
    assert res.exit_code == 2 and "not found" in res.output


def test_stereo_synth_then_train_from_the_folder(tmp_path, run_cli):
    res = run_cli("stereo", "synth", "--out", tmp_path / "data", "--count", 2, "--size", "80x64", "--supersample", 1)
    assert res.exit_code == 0, res.output
    assert len(list((tmp_path / "data" / "disp").glob("*.pfm"))) == 2
    res = run_cli("stereo", "train", "--data", f"folder:{tmp_path / 'data'}", "--out", tmp_path / "run",
                  "--steps", 2, "--batch", 1, "--size", "64x48", "--model", "dcdp-stereo-xs", "--max-disp", 48,
                  "--threads", 1, "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["steps"] == 2 and "step 2/2" in res.stderr
    from dcdp_capture.commands.options import parse_fraction_range
    from dcdp_capture.commands.stereo import synth
    from dcdp_capture.stereo.synth import NEAR_DISP_FRAC, TRAIN_FAMILIES

    default = next(p.default for p in synth.params if p.name == "near_disp")
    assert parse_fraction_range(default, "--near-disp") == NEAR_DISP_FRAC  # the CLI's defaults are the renderer's
    assert tuple(next(p.default for p in synth.params if p.name == "families").split(",")) == TRAIN_FAMILIES
    res = run_cli("stereo", "synth", "--out", tmp_path / "data2", "--count", 1, "--near-disp", "0.2,0.1")
    assert res.exit_code == 2 and "0 < LO <= HI <= 1" in res.output and not (tmp_path / "data2").exists()
    res = run_cli("stereo", "train", "--data", "nonsense", "--out", tmp_path / "run2", "--steps", 1)
    assert res.exit_code == 2 and "unknown training data" in res.output
    assert not (tmp_path / "run2").exists()  # nothing half-made left behind


def test_disparity_mask_is_build_gts_trust_rule(tmp_path, run_cli):
    from dcdp_capture.config import GtConfig
    from dcdp_capture.gt.rectified import gt_backend, rectified_stereo

    left, right = _pair_files(tmp_path)
    res = run_cli("disparity", left, right, "--out", tmp_path / "d.npy", "--mask", tmp_path / "m.npy", "--max-disp", 48, "--json")
    assert res.exit_code == 0, res.output
    mask = np.load(tmp_path / "m.npy")
    assert mask.shape == (64, 96) and mask.dtype == np.uint8 and set(np.unique(mask)) <= {0, 1}
    expected = rectified_stereo(read_image(left), read_image(right), gt_backend(GtConfig()), GtConfig(), max_disp_px=48)
    np.testing.assert_array_equal(mask, expected.trusted.astype(np.uint8))
    np.testing.assert_array_equal(np.load(tmp_path / "d.npy"), expected.disparity)
    assert json.loads(res.stdout)["trusted_fraction"] == pytest.approx(expected.trusted_fraction, abs=1e-4)


def test_disparity_adapt_fine_tunes_on_the_pair(tmp_path, run_cli, sessions_root):
    """--adapt with a session's [adapt] settings (two steps here): the answer changes, the weights file does not."""
    from dcdp_capture.stereo.backends import shipped_weights

    left, right = _pair_files(tmp_path)
    before = shipped_weights().read_bytes()  # a trained network (a random one may answer 0 everywhere)
    res = run_cli("session", "new", "s1")
    assert res.exit_code == 0, res.output
    toml = sessions_root / "s1" / "session.toml"
    toml.write_text(toml.read_text().replace("steps = 200", "steps = 2").replace("crop_w = 320", "crop_w = 64")
                    .replace("crop_h = 256", "crop_h = 48"))
    common = ("--max-disp", 48, "--no-flip-check", "--json")
    plain = run_cli("disparity", left, right, "--out", tmp_path / "p.npy", *common)
    adapted = run_cli("disparity", left, right, "--out", tmp_path / "a.npy", "--adapt", "--session", "s1", *common)
    assert plain.exit_code == 0 and adapted.exit_code == 0, adapted.output
    info = json.loads(adapted.stdout)
    assert info["adapted"] is True and "step 2/2" in adapted.stderr and "in memory" in info["model"]
    assert not np.array_equal(np.load(tmp_path / "p.npy"), np.load(tmp_path / "a.npy"))
    assert shipped_weights().read_bytes() == before
    res = run_cli("disparity", left, right, "--out", tmp_path / "s.npy", "--model", "sgbm", "--adapt")
    assert res.exit_code == 2 and "applies to the network" in res.output


def test_disparity_scale_and_match_detail_exclude_each_other(tmp_path, run_cli):
    left, right = _pair_files(tmp_path)
    res = run_cli("disparity", left, right, "--out", tmp_path / "x.npy", "--model", "sgbm", "--scale", 1, "--match-detail")
    assert res.exit_code == 2 and "give one" in res.output and "Traceback" not in res.output
    res = run_cli("disparity", left, right, "--out", tmp_path / "x.npy", "--model", "sgbm", "--match-detail")
    assert res.exit_code == 2 and "applies to the network" in res.output  # it matches the network's training renders
    res = run_cli("disparity", left, right, "--out", tmp_path / "x.npy", "--max-disp", 48, "--match-detail", "--json")
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["stereo_scale"] >= 1.0 and info["detail_raised"] == (info["stereo_scale"] > 1.0)
    assert (" (detail)" in res.stderr) == info["detail_raised"]
