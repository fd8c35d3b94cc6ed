"""build-gt's report (gt/report.py): the DP shift estimate, and the page in a real headless Chromium."""

from __future__ import annotations

import numpy as np

from dcdp_capture.gt.report import dp_shift_px

from ..conftest import page_check


def _shifted(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """``img`` moved by (dx, dy) px exactly (a phase ramp: no interpolation error to blur the test)."""
    fy, fx = np.fft.fftfreq(img.shape[0])[:, None], np.fft.fftfreq(img.shape[1])[None, :]
    return np.real(np.fft.ifft2(np.fft.fft2(img) * np.exp(-2j * np.pi * (fx * dx + fy * dy)))).astype(np.float32)


def test_the_dp_shift_estimate_recovers_a_known_shift():
    rng = np.random.default_rng(0)
    noise = np.fft.fft2(rng.random((200, 240)))
    fy, fx = np.fft.fftfreq(200)[:, None], np.fft.fftfreq(240)[None, :]
    base = np.real(np.fft.ifft2(noise * np.exp(-2 * (np.pi * 2.0) ** 2 * (fx**2 + fy**2)))) * 1000 + 500  # texture, σ 2 px
    for axis, shift in (("x", 0.3), ("y", -0.2)):
        d = (shift / 2, 0.0) if axis == "x" else (0.0, shift / 2)
        left, right = _shifted(base, -d[0], -d[1]), _shifted(base, d[0], d[1])  # the views move apart symmetrically
        est = dp_shift_px(left, right, axis)[30:-30, 30:-30]
        assert abs(np.nanmedian(est) - shift) < 0.02, (axis, np.nanmedian(est))
        other = dp_shift_px(left, right, "y" if axis == "x" else "x")[30:-30, 30:-30]  # nothing along the other axis
        assert abs(np.nanmedian(other)) < 0.02


def test_the_build_report_opens_in_a_browser(built_session, browser):
    index = built_session.report_dir / "build" / "index.html"
    html = index.read_text()
    assert "Trusted pixels" in html and "nearest" in html
    info = page_check(browser, index, "report_build_gt")
    assert info["title"].startswith("Ground truth of session")
    assert info["images"] and all(ok for _src, ok in info["images"]), info["images"]
