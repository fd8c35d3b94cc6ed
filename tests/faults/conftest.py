"""A small built session (SGBM backend: fast) that each fault test gets a private copy of."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dcdp_capture.calib.accuracy import write_true_calibration
from dcdp_capture.config import BoardConfig, GtConfig, SessionConfig
from dcdp_capture.gt.build import build_session
from dcdp_capture.session import Session
from dcdp_capture.sim import SimRigConfig, simulate_session


@pytest.fixture(scope="session")
def built_template(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("faults") / "sim"
    cfg = SessionConfig(board=BoardConfig(cols=9, rows=6, square_mm=25.0), gt=GtConfig(stereo_model="sgbm"))
    session = Session.create(root, cfg)
    simulate_session(session, pairs=3, calib_views=0, rig_config=SimRigConfig(size=(640, 480), seed=5, k1=0.02))
    write_true_calibration(session)
    build_session(session)
    return root


@pytest.fixture
def built(built_template, tmp_path) -> Session:
    dst = tmp_path / "sim"
    shutil.copytree(built_template, dst)
    return Session(dst)
