"""The calibration report (calib/report.py): rejected views shown with their reason, and the page
as a person sees it, in a real headless Chromium."""

from __future__ import annotations

import numpy as np

from dcdp_capture.imageio import write_image

from ..conftest import page_check


def test_rejected_views_are_drawn_with_their_reason(opencv_session, run_cli):
    s = opencv_session
    write_image(s.image_path("calib", "left", "0003", "jpg"), np.full((480, 640, 3), 128, np.uint8))  # no board in it
    r = run_cli("calibrate", s.root)
    assert r.exit_code == 0, r.output
    html = (s.report_dir / "index.html").read_text()
    assert "rejected.png" in html and "0003" in html and (s.report_dir / "rejected.png").stat().st_size > 5000
    # the rejection gone, the figure goes too (a stale one would show views that are used)
    write_image(s.image_path("calib", "left", "0003", "jpg"), np.asarray(_original(s, "0003")))
    assert run_cli("calibrate", s.root).exit_code == 0
    assert not (s.report_dir / "rejected.png").exists() and "rejected.png" not in (s.report_dir / "index.html").read_text()


def _original(session, view: str):
    from dcdp_capture.imageio import read_image

    return read_image(session.image_path("scenes", "left", view, "jpg"))  # the fixture copied each pair to both kinds


def test_the_report_opens_in_a_browser_with_every_figure(opencv_session, run_cli, browser):
    assert run_cli("calibrate", opencv_session.root).exit_code == 0
    assert run_cli("rectify", opencv_session.root).exit_code == 0
    info = page_check(browser, opencv_session.report_dir / "index.html", "report_calibrate")
    assert info["title"] == "Calibration report"
    assert len(info["images"]) >= 5 and all(ok for _src, ok in info["images"]), info["images"]
