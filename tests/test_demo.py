"""`dcdp demo`, the README's main command: every stage on the simulated rig, checked against truth."""

from __future__ import annotations

import json

import numpy as np


def test_demo_runs_every_stage_and_resumes(run_cli, tmp_path):
    out = tmp_path / "demo"
    args = ("demo", "--out", out, "--pairs", "3", "--calib-views", "14", "--train-epochs", "1", "--workers", "1")
    result = run_cli(*args)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "demo_summary.json").read_text())
    stages = summary["stages"]
    assert list(stages) == ["capture", "calibrate", "rectify", "build-gt", "train", "eval"]
    assert stages["calibrate"]["baseline_error_pct"] < 1.0  # against the simulator's true baseline
    assert stages["build-gt"]["built"] == 3
    assert stages["build-gt"]["stereo_model"] == "fused"  # build-gt's default backend: SGBM and the bundled network
    assert stages["build-gt"]["vs_truth"]["median_px"] < 0.5  # docs/demo.md: ~0.1 px; a loose, honest bound
    metrics = json.loads((out / "session" / "out" / "eval" / "metrics.json").read_text())
    assert set(metrics["metrics"]) == {"aiwe1", "aiwe2", "one_minus_srcc"}
    assert all(np.isfinite(v) for v in metrics["metrics"].values())
    assert "eval" in result.stdout and "vs_truth" in result.stdout
    again = run_cli(*args)  # resumes: nothing is captured, calibrated or built twice
    assert again.exit_code == 0
    resumed = json.loads((out / "demo_summary.json").read_text())["stages"]
    assert resumed["build-gt"]["built"] == 3
    assert resumed["capture"]["seconds"] < stages["capture"]["seconds"]
