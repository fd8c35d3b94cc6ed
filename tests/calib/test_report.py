"""The calibration report (calib/report.py): rejected views shown with their reason, and the page
as a person sees it, in a real headless Chromium."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dcdp_capture.imageio import write_image

SCREENSHOT_ENV = "DCDP_SCREENSHOT_DIR"  # set it to write the docs' screenshots (docs/img/report_*.png)


def page_check(browser, index: Path, name: str) -> dict:
    """Open ``index`` from disk; every <img> decoded; a screenshot of the top of the page when asked."""
    browser.set_window_size(1280, 900)
    browser.get(index.resolve().as_uri())
    info = browser.execute_script(
        "return {title: document.querySelector('h1').textContent, "
        "images: Array.from(document.images).map(i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0])};")
    if os.environ.get(SCREENSHOT_ENV):
        out = Path(os.environ[SCREENSHOT_ENV])
        out.mkdir(parents=True, exist_ok=True)
        height = min(2400, browser.execute_script("return document.body.scrollHeight"))
        browser.set_window_size(1280, height)
        browser.save_screenshot(str(out / f"{name}.png"))
    return info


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
