"""`dcdp import google-dp` on a small fixture in the layout of Garg et al.'s data (tests/importers/googledp.py)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from dcdp_capture.difuse.metrics import dp_metrics
from dcdp_capture.imageio import read_image
from dcdp_capture.importers import GoogleDpOptions, import_google_dp
from dcdp_capture.importers.common import ImporterError
from dcdp_capture.shards import ShardReader, verify_shard

from .googledp import write_google_dp

OFFICIAL = (512, 384)  # rows, columns of dual_pixels/eval/script.py


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("gdp")
    return root, write_google_dp(root)


@pytest.fixture(scope="module")
def imported(data, tmp_path_factory):
    root, inv_true = data
    out = tmp_path_factory.mktemp("gdp-out")
    return import_google_dp(root, out, GoogleDpOptions(black_level=1024)), inv_true, root


def test_shard_is_the_official_crop_with_measured_axis_and_sign(imported):
    summary, inv_true, _ = imported
    assert summary["size"] == [384, 512] and summary["crop"] == "official" and summary["samples"] == 3
    assert (summary["dp_axis"], summary["dp_sign"]) == ("x", -1)  # as the fixture renders them
    [shard] = summary["shards"]
    assert verify_shard(shard) == []
    with ShardReader(shard) as r:
        assert r.kind == "rgbdpd" and set(r.arrays) == {"rgb", "dp_left", "dp_right", "inv_depth", "mask", "confidence"}
        y0, x0 = (544 - 512) // 2, (416 - 384) // 2
        for i in range(len(r)):
            s = r.read(i)
            true = inv_true[r.pair_id(i)][y0:y0 + 512, x0:x0 + 384]
            m = s["mask"] > 0
            # affine in the true inverse depth (8-bit quantisation aside), growing with it
            assert np.corrcoef(s["inv_depth"][m], true[m])[0, 1] > 0.999
            assert (s["confidence"][~m] == 0).all() and np.allclose(s["confidence"][m], 0.9, atol=1e-3)


def test_metrics_match_the_official_protocol(imported):
    """Any prediction scores the same on the shard as the official script would on the raw files."""
    summary, inv_true, root = imported
    rng = np.random.default_rng(0)
    with ShardReader(summary["shards"][0]) as r:
        for i in range(len(r)):
            cap = r.pair_id(i)
            raw_gt = read_image(next((root / "test" / "merged_depth" / cap).rglob("*_center.png"))).astype(np.float32) / 255
            raw_conf = np.full(raw_gt.shape, 0.9, np.float32)
            raw_conf[:, : raw_gt.shape[1] // 8] = 0
            pred_full = inv_true[cap] + rng.normal(0, 0.05, raw_gt.shape).astype(np.float32)  # a noisy predictor
            official = dp_metrics(pred_full, raw_gt, raw_conf, crop=OFFICIAL)
            s = r.read(i)
            y0, x0 = (raw_gt.shape[0] - 512) // 2, (raw_gt.shape[1] - 384) // 2
            ours = dp_metrics(pred_full[y0:y0 + 512, x0:x0 + 384], s["inv_depth"],
                              s["mask"] * s["confidence"].astype(np.float32))
            assert ours["aiwe1"] == pytest.approx(official["aiwe1"], rel=1e-4)
            assert ours["aiwe2"] == pytest.approx(official["aiwe2"], rel=1e-4)
            # ranks of an 8-bit target hold ties, and flipping it reverses their order (the reference's
            # unstable tf.argsort leaves tie order open anyway): close, not equal
            assert ours["one_minus_srcc"] == pytest.approx(official["one_minus_srcc"], abs=3e-3)


def test_near_high_order_keeps_even_the_rank_ties(data, tmp_path):
    root, inv_true = data
    summary = import_google_dp(root, tmp_path, GoogleDpOptions(depth_order="near-high", dp_axis="x", dp_sign=1, limit=1))
    with ShardReader(summary["shards"][0]) as r:
        cap, s = r.pair_id(0), r.read(0)
    raw_gt = read_image(next((root / "test" / "merged_depth" / cap).rglob("*_center.png"))).astype(np.float32) / 255
    pred = inv_true[cap] + np.random.default_rng(1).normal(0, 0.05, raw_gt.shape).astype(np.float32)
    y0, x0 = (raw_gt.shape[0] - 512) // 2, (raw_gt.shape[1] - 384) // 2
    conf = s["mask"] * s["confidence"].astype(np.float32)
    ours = dp_metrics(pred[y0:y0 + 512, x0:x0 + 384], s["inv_depth"], conf)
    official = dp_metrics(pred[y0:y0 + 512, x0:x0 + 384], raw_gt[y0:y0 + 512, x0:x0 + 384], conf)
    assert ours["one_minus_srcc"] == official["one_minus_srcc"]
    assert ours["aiwe1"] == pytest.approx(official["aiwe1"], rel=1e-4)


def test_given_axis_train_split_uncropped_and_npy_confidence(tmp_path):
    write_google_dp(tmp_path / "data", n=1, hw=(160, 120), axis="y", split="train", conf_npy=True)
    opts = GoogleDpOptions(split="train", dp_axis="y", dp_sign=-1, black_level=1024)
    summary = import_google_dp(tmp_path / "data", tmp_path / "out", opts)
    assert summary["crop"] == "none" and summary["size"] == [120, 160] and summary["dp_axis"] == "y"
    assert summary["dp_max_seen"] <= 1024 + 14000
    with ShardReader(summary["shards"][0]) as r:
        assert r.attrs["eval_crop"] == "none" and r.attrs["dp_sign_method"] == "given"


def test_wrong_layouts_fail_in_one_sentence(data, tmp_path):
    root, _ = data
    with pytest.raises(ImporterError, match="no merged_depth/ folder"):
        import_google_dp(tmp_path, tmp_path / "o", GoogleDpOptions())
    bad = tmp_path / "bad"
    shutil.copytree(root / "test", bad / "test")
    shutil.rmtree(bad / "test" / "raw_right_pd")
    with pytest.raises(ImporterError, match="the raw_right_pd/ folder is missing"):
        import_google_dp(bad, tmp_path / "o", GoogleDpOptions())
    shutil.copytree(root / "test" / "raw_right_pd", bad / "test" / "raw_right_pd")
    for f in (bad / "test" / "merged_conf").rglob("*.exr"):
        f.unlink()
        break
    with pytest.raises(ImporterError, match=r"no \*_center.exr or \*_center.npy for capture"):
        import_google_dp(bad, tmp_path / "o", GoogleDpOptions())
    small = tmp_path / "small"
    write_google_dp(small, n=1, hw=(160, 120))
    with pytest.raises(ImporterError, match="smaller than the official 384x512 evaluation crop"):
        import_google_dp(small, tmp_path / "o", GoogleDpOptions(dp_axis="x", dp_sign=1))
    with pytest.raises(ImporterError, match="white level"):
        import_google_dp(small, tmp_path / "o", GoogleDpOptions(black_level=5, white_level=5))
    assert not list((tmp_path / "o").glob("*.h5")) if (tmp_path / "o").exists() else True


def test_cli_reruns_skip(data, tmp_path, run_cli):
    root, _ = data
    args = ("import", "google-dp", root, "--out", tmp_path / "out", "--black-level", "1024", "--dp-axis", "x", "--dp-sign", "-1",
            "--limit", "2")
    first = run_cli(*args)
    assert first.exit_code == 0, first.output
    assert "2 samples at 384x512" in first.stdout and "crop official, dp_axis x, dp_sign -1" in first.stdout
    again = run_cli(*args)
    assert again.exit_code == 0 and "already there" in again.stdout
    other = run_cli(*args[:-1], "3")
    assert other.exit_code == 2 and "exists from another import" in other.stderr


@pytest.mark.slow
def test_dcdp_eval_runs_the_official_protocol_on_imported_shards(imported, tmp_path, run_cli):
    """train (one tiny epoch) and eval on the 384x512 test shard: whole samples = the official crop."""
    summary, _, _ = imported
    shard = summary["shards"][0]
    trained = run_cli("train", "--data", shard, "--out", tmp_path / "run", "--epochs", "1", "--size", "64x64", "--batch-size", "2")
    assert trained.exit_code == 0, trained.output
    result = run_cli("eval", "--checkpoint", tmp_path / "run" / "best.pt", "--data", shard, "--out", tmp_path / "eval", "--json")
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert metrics["samples"] == 3 and all(np.isfinite(v) for v in metrics["metrics"].values())
