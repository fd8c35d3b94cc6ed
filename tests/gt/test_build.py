"""build-gt end to end on a simulated session, against the exact truth of the original left plane."""

from __future__ import annotations

import numpy as np

from dcdp_capture.gt.build import build_session, load_geometry
from dcdp_capture.gt.pair import build_pair
from dcdp_capture.gt.truth_eval import TruthBackend, evaluate_shards_against_truth, pair_errors_px
from dcdp_capture.imageio import write_image
from dcdp_capture.session import Session
from dcdp_capture.shards import ShardReader, verify_shard


def disparity_error_px(session, pair_id, sample) -> np.ndarray:
    g = load_geometry(session)
    return pair_errors_px(session, pair_id, sample, g.f_rect_px, g.baseline_mm, g.image_size)[0]


def test_exact_backprojection_of_true_disparity_recovers_the_true_depth(truth_session):
    g = load_geometry(truth_session)
    result = build_pair(truth_session, "0001", g, TruthBackend(truth_session, "0001", g), "exact")
    err = disparity_error_px(truth_session, "0001", result.sample)
    assert result.valid_fraction > 0.6
    assert np.median(err) < 0.02 and np.percentile(err, 99) < 0.3


def test_session_build_with_sgbm_writes_valid_shards_and_resumes(truth_session):
    said = []
    summary = build_session(truth_session, model="sgbm", progress=said.append)
    assert summary.built == 2 and summary.failed == {}
    # the fixture's session.toml chose sgbm: the build says so, and what this version's default is
    assert summary.gt_not_default == {"stereo_model": {"value": "sgbm", "default": "fused"}}
    assert summary.flip_check is False  # a network's check: SGBM has none
    assert any("stereo_model = 'sgbm' (default 'fused')" in line for line in said)
    shard = truth_session.root / summary.shards[0]
    assert verify_shard(shard) == []
    with ShardReader(shard) as r:
        attrs = r.attrs
        assert len(r) == 2 and attrs["backproject"] == "exact" and attrs["stereo_model"] == "sgbm"
        assert attrs["crop_px"] == 40 and attrs["dp_axis"] == "y" and "calibration_sha256" in attrs
        sample = r.read(0)
    assert np.median(disparity_error_px(truth_session, "0001", sample)) < 1.0  # SGBM at 640x480 (stereo_max_mpx), honest bound
    scores = evaluate_shards_against_truth(truth_session, [shard])
    assert scores["samples"] == 2 and scores["median_px"] < 1.0 and 20 < scores["kept_pct"] <= 100
    assert truth_session.manifest().stage_done("build-gt")
    again = build_session(truth_session, model="sgbm")
    assert again.rebuilt_now == 0
    # a new user mask changes that pair's key only
    write_image(truth_session.mask_path("0002"), np.full((480, 640), 255, np.uint8))
    third = build_session(truth_session, model="sgbm")
    assert third.rebuilt_now == 1
    with ShardReader(truth_session.root / third.shards[0]) as r:
        assert not r.read(1)["mask"].any()  # everything masked out by the user


def test_pairs_without_dp_are_skipped_and_reported(truth_session):
    truth_session.dp_path("0002", "right").unlink()
    summary = build_session(truth_session, model="sgbm")
    assert summary.built == 1 and "no DP right view" in summary.failed["0002"]
    assert truth_session.manifest().pair("scenes", "0002")["flags"]["build_failed"]


def test_nothing_built_is_not_success_and_printed_paths_paste(run_cli, truth_session, tmp_path, monkeypatch):
    """0 of N pairs built exits non-zero; the shard paths build-gt prints are accepted by the next
    command from another working directory."""
    import json

    result = run_cli("build-gt", str(truth_session.root), "--stereo-model", "sgbm", "--json")
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["session_path"] == str(truth_session.root.resolve())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert run_cli("shards", "verify", *summary["shard_paths"]).exit_code == 0
    for pid in ("0001", "0002"):
        truth_session.dp_path(pid, "right").unlink()
    result = run_cli("build-gt", str(truth_session.root), "--model", "sgbm", "--force")
    assert result.exit_code == 2 and "built none of the 2 scene pairs (the first: scene pair 0001 has no DP right view" in result.stderr


def test_cli_errors(run_cli, truth_session, tmp_path, monkeypatch):
    from dcdp_capture.stereo import backends

    monkeypatch.setattr(backends, "shipped_weights", lambda: None)  # an installation without the weights file
    result = run_cli("build-gt", str(truth_session.root), "--model", "shipped")
    assert result.exit_code == 2 and "no trained stereo weights" in result.stderr
    (truth_session.calibration_path).unlink()
    result = run_cli("build-gt", str(truth_session.root), "--model", "sgbm")
    assert result.exit_code == 2 and "run `dcdp calibrate" in result.stderr


def test_new_weights_at_the_same_path_rebuild_the_pairs(truth_session, tmp_path):
    """The resume key holds the weights' hash, not their path: retrained (or newly shipped) weights rebuild."""
    import torch

    from dcdp_capture.stereo.checkpoint import save_checkpoint
    from dcdp_capture.stereo.model import create_model

    torch.set_num_threads(1)
    ckpt = tmp_path / "net.pt"
    torch.manual_seed(0)
    save_checkpoint(ckpt, create_model("dcdp-stereo-xs"))
    first = build_session(truth_session, model=str(ckpt))
    assert first.rebuilt_now == 2 and first.flip_check is True  # [gt] flip_check's default
    assert build_session(truth_session, model=str(ckpt)).rebuilt_now == 0
    torch.manual_seed(1)
    save_checkpoint(ckpt, create_model("dcdp-stereo-xs"))
    assert build_session(truth_session, model=str(ckpt)).rebuilt_now == 2


def test_row_alignment_rescues_sgbm_on_a_misaligned_rig(tmp_path):
    """Scene pairs shot after the rig moved (rows 2 px off): SGBM's ground truth is right again with
    [gt] row_align (the default), and the shards record what was measured."""
    import dataclasses

    from dcdp_capture.config import BoardConfig, GtConfig, SessionConfig, dump_toml
    from dcdp_capture.sim import SimRigConfig, simulate_session
    from dcdp_capture.testing.calib_truth import write_true_calibration

    session = Session.create(tmp_path / "moved", SessionConfig(board=BoardConfig(cols=9, rows=6, square_mm=25.0),
                                                               gt=GtConfig(stereo_model="sgbm")))
    simulate_session(session, pairs=2, calib_views=0, rig_config=SimRigConfig(size=(640, 480), seed=3, k1=0.05, scene_misalign_px=2.0))
    write_true_calibration(session)  # the rig as calibrated, before it moved
    aligned = build_session(session, model="sgbm")
    on = evaluate_shards_against_truth(session, [session.root / p for p in aligned.shards])
    with ShardReader(session.root / aligned.shards[0]) as r:
        offsets = [r.meta(i)["row_offset"] for i in range(len(r))]
        scales = [r.meta(i)["stereo_scale"] for i in range(len(r))]  # per pair ([gt] match_detail may raise it)
    assert all(o["row_offset_applied"] and abs(abs(o["row_offset_px"]) - 2.0) < 0.5 for o in offsets)
    assert all(1.0 <= s <= 2.0 for s in scales)  # 640x480: the 3 MP budget lets it run at its own size or above
    cfg = session.config
    session.config_path.write_text(dump_toml(dataclasses.replace(cfg, gt=dataclasses.replace(cfg.gt, row_align=False))))
    plain = build_session(Session(session.root), model="sgbm")
    off = evaluate_shards_against_truth(session, [session.root / p for p in plain.shards])
    assert plain.rebuilt_now == 2
    assert on["bad2_pct"] < 0.6 * off["bad2_pct"] and on["kept_pct"] > off["kept_pct"]


def test_workers_share_the_cores_out_and_one_worker_uses_them_all(monkeypatch, truth_session):
    import os

    import cv2
    import torch

    from dcdp_capture.gt import build

    monkeypatch.setattr(os, "sched_getaffinity", lambda _pid: {0, 1, 2, 3})
    assert [build.worker_threads(w) for w in (1, 2, 3, 4, 8)] == [4, 2, 1, 1, 1]
    before = torch.get_num_threads(), cv2.getNumThreads()
    try:
        build._init_worker(str(truth_session.root), "sgbm", "cpu", threads=3)  # what a worker (or the in-process path) runs first
        assert torch.get_num_threads() == 3 and cv2.getNumThreads() == 3
    finally:
        torch.set_num_threads(before[0])
        cv2.setNumThreads(before[1])


def test_workers_start_clean_after_the_parent_ran_torch_on_several_threads(truth_session):
    """A forked child of a process whose thread pools exist (torch's OpenMP, OpenCV's) can hang in
    its first parallel call; the build's workers are spawned, so a build with 2 workers after
    2-thread work in the parent finishes."""
    import subprocess
    import sys

    script = (
        "import cv2, numpy as np, torch\n"
        "torch.set_num_threads(2); (torch.randn(512, 512) @ torch.randn(512, 512)).sum()  # OpenMP threads now exist\n"
        "cv2.setNumThreads(2); cv2.GaussianBlur(np.random.rand(2000, 2000).astype(np.float32), (0, 0), 3)  # and OpenCV's\n"
        "from dcdp_capture.session import Session\n"
        "from dcdp_capture.gt.build import build_session\n"
        f"s = build_session(Session({str(truth_session.root)!r}), model='sgbm', workers=2, force=True)\n"
        "print('built', s.built)\n"
    )
    env = {**__import__("os").environ, "OMP_NUM_THREADS": "2"}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240, env=env)
    assert done.returncode == 0 and "built 2" in done.stdout, done.stderr[-2000:]
