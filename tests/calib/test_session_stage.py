"""`dcdp calibrate` and `dcdp rectify` (session_stage through the CLI) on a session of the OpenCV sample pairs."""

import json

import cv2
import numpy as np


def test_calibrate_writes_outputs_and_skips_when_unchanged(opencv_session, run_cli):
    s = opencv_session
    r = run_cli("calibrate", s.root, "--json")
    assert r.exit_code == 0, r.output
    assert f"calibrate: report at {(s.report_dir / 'index.html').resolve()}" in r.stderr  # its own stage's name, a path that pastes
    summary = json.loads(r.stdout)
    assert summary["rms_calib_px"] <= 0.30 and summary["skipped"] is False
    doc = json.loads((s.calibration_path).read_text())
    assert doc["calib_scale"] == 1.0 and doc["provenance"]["calib_inputs_sha256"]
    assert doc["nominal_baseline_mm"] == 25.0
    with np.load(s.maps_path) as maps:
        assert maps["left_map1"].shape == (480, 640, 2) and maps["left_map1"].dtype == np.int16
    html = (s.report_dir / "index.html").read_text()
    for fig in ("coverage.png", "per_view_rms.png", "rectified_pair.png", "baseline.png"):
        assert fig in html and (s.report_dir / fig).stat().st_size > 1000
    stage = s.manifest().stage("calibrate")
    assert stage["status"] == "done" and stage["views_used"] == 13

    mtime = (s.calibration_path).stat().st_mtime_ns
    again = run_cli("calibrate", s.root, "--json")
    assert json.loads(again.stdout)["skipped"] is True
    assert (s.calibration_path).stat().st_mtime_ns == mtime
    forced = run_cli("calibrate", s.root, "--force", "--no-report", "--json")
    assert json.loads(forced.stdout)["skipped"] is False


def test_changed_input_recalibrates_and_reports_the_missing_side(opencv_session, run_cli):
    s = opencv_session
    assert run_cli("calibrate", s.root, "--no-report").exit_code == 0
    # the operator drops one right image: the pair is reported, the calibration redone
    s.image_path("calib", "right", "0003", "jpg").unlink()
    r = run_cli("calibrate", s.root, "--no-report", "--json")
    assert r.exit_code == 0 and json.loads(r.stdout)["skipped"] is False
    doc = json.loads((s.calibration_path).read_text())
    assert "0003" not in doc["views_used"]
    assert {"view": "0003", "stage": "files", "reason": "no image in calib/right"} in doc["views_rejected"]


def test_calibrate_without_boards_exits_2(sessions_root, run_cli, tmp_path):
    r = run_cli("session", "new", "empty")
    assert r.exit_code == 0
    root = sessions_root / "empty"
    for i in range(1, 7):
        for side in ("left", "right"):
            cv2.imwrite(str(root / "calib" / side / f"{i:04d}.png"), np.full((120, 160), 90, np.uint8))
    r = run_cli("calibrate", "empty")
    assert r.exit_code == 2
    assert "only 0 of 6 calibration pairs" in r.output and "Traceback" not in r.output
    assert json.loads((root / "manifest.json").read_text())["stages"]["calibrate"]["status"] == "failed"


def test_a_board_config_that_is_not_the_printed_board_says_so(opencv_session, run_cli):
    """OpenCV's real 9x6 sample pairs calibrated with [board] cols = 10: every view is rejected, and the
    error names the likely cause, not only the first rejected pair."""
    toml = opencv_session.config_path
    toml.write_text(toml.read_text().replace("cols = 9", "cols = 10", 1))  # (8 would be found: a sub-board)
    r = run_cli("calibrate", opencv_session.root, "--no-report")
    assert r.exit_code == 2 and "only 0 of 13 calibration pairs" in r.output
    assert "13 of 13 rejected pairs show no board at all: check that [board] cols and rows count the printed board's INNER corners" in r.output


def test_rectify_measures_and_flags(opencv_session, run_cli):
    s = opencv_session
    assert run_cli("rectify", s.root).exit_code == 2  # not calibrated yet: one clear sentence
    with s.update_manifest() as m:  # the pairs as capture would have listed them
        for pid in s.complete_pairs("scenes"):
            m.add_pair("scenes", pid, {side: f"scenes/{side}/{pid}.jpg" for side in ("left", "right")}, source="test")
    assert run_cli("calibrate", s.root, "--no-report").exit_code == 0
    # scene 0014: the right image moved down by 3 px (the rig shifted between shots), saved
    # as PNG in colour while its left side is a grey JPEG
    p = s.image_path("scenes", "right", "0014", "jpg")
    img = cv2.imread(str(p))
    cv2.imwrite(str(p.with_suffix(".png")), cv2.warpAffine(img, np.float32([[1, 0, 0], [0, 1, 3]]), img.shape[1::-1]))
    p.unlink()
    r = run_cli("rectify", s.root, "--json")
    assert r.exit_code == 0, r.output
    assert "rectify: report at " in r.stderr and "calibrate: report at" not in r.stderr
    out = json.loads(r.stdout)
    rows = {p["pair_id"]: p for p in out["pairs"]}
    assert len(rows) == 13 and all(p["n_matches"] > 10 for p in rows.values())
    assert abs(rows["0014"]["median_dy_px"] + 3.0) < 0.5
    assert set(out["assessment"]["misaligned"]) == {"0014"}
    # the shift at the end of the session moves the trend of the offsets: drift, on 0014 only
    assert out["assessment"]["drift"] and set(out["assessment"]["drift_pairs"]) == {"0014"}
    assert (s.rectified_dir / "0001.jpg").exists()
    m = s.manifest()
    assert "misaligned" in m.pair("scenes", "0014")["flags"]
    assert "drift" in m.pair("scenes", "0014")["flags"]
    assert "misaligned" not in m.pair("scenes", "0001")["flags"] and "drift" not in m.pair("scenes", "0001")["flags"]
    assert m.stage("rectify")["status"] == "done" and m.stage("rectify")["misaligned"] == ["0014"]
    html = (s.report_dir / "index.html").read_text()
    assert "residuals_session.png" in html and "Misaligned" in html
    again = run_cli("rectify", s.root, "--json")  # reuses the measured pairs
    assert json.loads(again.stdout)["pairs"] == out["pairs"]
