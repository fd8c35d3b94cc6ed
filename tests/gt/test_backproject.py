"""Back-projection geometry, each result checked by an independent route through the forward model."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dcdp_capture.gt.backproject import (
    depth_along_original_axis,
    original_to_rectified,
    sample_disparity,
    sign_method_error,
)

# the independent route below converges fully (plain undistortPoints stops after 5 iterations)
EXACT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def phone_rig(k1: float, size=(4000, 3000)):
    """A plausible S23-like stereo calibration at full resolution (fx ~ 3030 px at 4000 wide)."""
    w, h = size
    f = 0.7575 * w
    K1 = np.array([[f, 0, w / 2 - 3.2], [0, f * 1.001, h / 2 + 4.1], [0, 0, 1]])
    K2 = np.array([[f * 1.004, 0, w / 2 + 5.0], [0, f * 1.005, h / 2 - 2.0], [0, 0, 1]])
    D1 = np.array([k1, -0.2 * k1, 2e-4, -1e-4, 0.0])
    D2 = np.array([k1 * 0.9, -0.15 * k1, -1e-4, 2e-4, 0.0])
    R, _ = cv2.Rodrigues(np.array([0.004, -0.006, 0.003]))
    T = np.array([-25.0, 0.3, -0.2])
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K1, D1, K2, D2, (w, h), R, T, alpha=0)
    return K1, D1, R1, P1, P2


def test_exact_map_round_trips_through_the_forward_model():
    K, D, R1, P1, _ = phone_rig(0.05, size=(640, 480))
    mx, my = original_to_rectified((640, 480), K, D, R1, P1, "exact")
    ys, xs = np.mgrid[0:480:37, 0:640:41]
    rect = np.stack([mx[ys, xs], my[ys, xs]], -1).reshape(-1, 2).astype(np.float64)
    # rectified pixel -> ray in the rectified frame -> original frame -> distort + project (OpenCV's forward model)
    ray_r = np.c_[(rect[:, 0] - P1[0, 2]) / P1[0, 0], (rect[:, 1] - P1[1, 2]) / P1[1, 1], np.ones(len(rect))]
    ray_o = ray_r @ R1  # R1ᵀ applied to row vectors
    back, _ = cv2.projectPoints(ray_o, np.zeros(3), np.zeros(3), K, D)
    err = np.abs(back[:, 0, :] - np.c_[xs.ravel(), ys.ravel()])
    assert err.max() < 2e-3  # float32 map storage; the solve itself converges to ~1e-9 px


def test_sign_method_error_grows_quadratically_with_k1_on_a_12mp_phone():
    small = sign_method_error((4000, 3000), *phone_rig(0.01)[:4], step_px=50)
    large = sign_method_error((4000, 3000), *phone_rig(0.05)[:4], step_px=50)
    assert small["max_px"] < 1.0 < large["max_px"]
    assert 15 < large["max_px"] / small["max_px"] < 30  # ~ (0.05/0.01)^2 = 25: the k1^2 term dominates
    assert small["median_px"] < small["p95_px"] <= small["max_px"]


def test_sign_method_agrees_with_exact_without_distortion():
    K, D, R1, P1, _ = phone_rig(0.0, size=(320, 240))
    D = np.zeros(5)
    ex = original_to_rectified((320, 240), K, D, R1, P1, "exact")
    sg = original_to_rectified((320, 240), K, D, R1, P1, "sign")
    assert np.abs(ex[0] - sg[0]).max() < 1e-3 and np.abs(ex[1] - sg[1]).max() < 1e-3


def test_sampling_never_blends_across_a_depth_edge_and_is_bilinear_on_ramps():
    h, w = 40, 60
    disp = np.where(np.arange(w)[None, :] < 30, 10.0, 50.0).repeat(h, 0).astype(np.float32)
    valid = np.ones((h, w), bool)
    my, mx = np.mgrid[0:h, 0:w].astype(np.float32)
    out, ok = sample_disparity(disp, valid, mx + 0.5, my + 0.25)
    assert set(np.unique(out[ok]).tolist()) <= {10.0, 50.0}
    ramp = (np.arange(w, dtype=np.float32)[None, :] * 0.1 + 5).repeat(h, 0)
    out, ok = sample_disparity(ramp, valid, mx + 0.3, my)
    np.testing.assert_allclose(out[ok], (ramp + 0.03)[ok], atol=1e-5)
    assert not ok[:, -1].any()  # samples past the last column are outside


def test_invalid_rectified_pixels_stay_invalid():
    disp = np.full((20, 20), 8.0, np.float32)
    valid = np.ones((20, 20), bool)
    valid[5:10, 5:10] = False
    my, mx = np.mgrid[0:20, 0:20].astype(np.float32)
    out, ok = sample_disparity(disp, valid, mx, my)
    assert not ok[6:9, 6:9].any() and (out[~ok] == 0).all()


@pytest.mark.parametrize("method", ["exact", "sign"])
def test_depth_along_original_axis_matches_ray_plane_intersection(method):
    size = (640, 480)
    K, D, R1, P1, P2 = phone_rig(0.02, size=size)
    baseline_mm = abs(P2[0, 3] / P2[0, 0])
    z_rect_m = 1.2  # a plane fronto-parallel in the RECTIFIED frame: constant disparity
    d = P1[0, 0] * baseline_mm / 1000.0 / z_rect_m
    disp = np.full((size[1], size[0]), d, np.float32)
    mx, my = original_to_rectified(size, K, D, R1, P1, method)
    sampled, valid = sample_disparity(disp, np.ones_like(disp, bool), mx, my)
    z = depth_along_original_axis(mx, my, sampled, valid, R1, P1, baseline_mm)
    # independent route: exact undistorted ray in the ORIGINAL frame meets the plane R1[2]·X = z_rect
    ys, xs = np.mgrid[20:460:40, 20:620:40]
    pts = np.c_[xs.ravel(), ys.ravel()].astype(np.float64)[:, None, :]
    ray = cv2.undistortPointsIter(pts, K, D, None, None, EXACT_CRITERIA)[:, 0, :]
    ray = np.c_[ray, np.ones(len(ray))]
    z_true = z_rect_m / (ray @ R1[2])
    err = np.abs(z[ys, xs].ravel() - z_true)
    if method == "exact":
        assert err.max() < 1e-5 * z_rect_m
    else:  # the approximation lands on the same plane (constant disparity) but off by a fraction
        assert err.max() < 1e-2 * z_rect_m
