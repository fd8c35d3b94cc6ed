"""calibration.json as a typed object (calib/calibration.py): what calibrate writes reads back, and a
file that lacks what the later stages need fails at load with one sentence."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcdp_capture.calib.calibration import StereoCalibration, read_calibration
from dcdp_capture.calib.pipeline import calibrate_images, calibration_dict
from dcdp_capture.calib.session_stage import load_calibration
from dcdp_capture.calib.stereo import CalibrationError
from dcdp_capture.config import BoardConfig, CalibrationConfig
from dcdp_capture.errors import SessionError
from dcdp_capture.fsutil import atomic_write_json

BOARD = BoardConfig(cols=9, rows=6, square_mm=25.0)


@pytest.fixture(scope="module")
def sample_doc(opencv_pairs, tmp_path_factory):
    """The calibration.json of OpenCV's real stereo sample, written as calibrate writes it."""
    cal = calibrate_images(*opencv_pairs, BOARD, CalibrationConfig(scale=1.0))
    path = tmp_path_factory.mktemp("cal") / "calibration.json"
    atomic_write_json(path, calibration_dict(cal, provenance={"command": "test"}))
    return path, cal


def test_what_calibrate_writes_reads_back_typed(sample_doc):
    path, cal = sample_doc
    c = read_calibration(path)
    assert isinstance(c, StereoCalibration)
    assert c.image_size == (640, 480) and c.rectified_size == (640, 480) and c.calib_scale == 1.0
    np.testing.assert_allclose(c.K_left, cal.K_left)
    np.testing.assert_allclose(c.P1, cal.rect.P1)
    np.testing.assert_allclose(c.Q, cal.rect.Q)
    assert c.P1.shape == (3, 4) and c.T.shape == (3,) and c.D_left.ndim == 1 and c.K_left.dtype == np.float64
    assert c.baseline_mm == pytest.approx(cal.baseline_mm) and c.f_rect_px == pytest.approx(cal.rect.P1[0, 0])
    assert c.document["rms_px"] == pytest.approx(cal.stereo.rms_calib_px)  # the rest of the file, as read
    with pytest.raises(TypeError):
        c.document["rms_px"] = 0.0  # read-only


def _write(tmp_path, doc) -> str:
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_missing_key_names_the_key_and_the_fix(sample_doc, tmp_path):
    doc = json.loads(sample_doc[0].read_text())
    del doc["P1"]
    with pytest.raises(CalibrationError, match=r"has no 'P1'.*dcdp calibrate"):
        read_calibration(_write(tmp_path, doc))


def test_a_matrix_of_the_wrong_shape_is_refused(sample_doc, tmp_path):
    doc = json.loads(sample_doc[0].read_text())
    doc["P1"] = doc["P1"][:2]
    with pytest.raises(CalibrationError, match=r"'P1' must be 3x4, not 2x4"):
        read_calibration(_write(tmp_path, doc))
    doc = json.loads(sample_doc[0].read_text())
    doc["image_size"] = [640]
    with pytest.raises(CalibrationError, match=r"'image_size' must be \[width, height\]"):
        read_calibration(_write(tmp_path, doc))


def test_unreadable_files_are_one_sentence(tmp_path):
    bad = tmp_path / "calibration.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="not readable JSON"):
        read_calibration(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(CalibrationError, match="JSON object"):
        read_calibration(bad)
    with pytest.raises(CalibrationError, match="missing"):
        read_calibration(tmp_path / "none.json")


def test_a_session_without_calibration_says_to_calibrate(sessions_root):
    from dcdp_capture.config import SessionConfig
    from dcdp_capture.session import Session

    session = Session.create(sessions_root / "uncal", SessionConfig(board=BOARD))
    with pytest.raises(SessionError, match="run `dcdp calibrate"):
        load_calibration(session)
