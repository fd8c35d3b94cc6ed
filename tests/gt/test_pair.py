"""The pure ground-truth function (gt/pair.py ``ground_truth``) on arrays, without a session."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dcdp_capture.calib.calibration import StereoCalibration
from dcdp_capture.config import GtConfig
from dcdp_capture.gt.pair import Geometry, PairInputs, ground_truth

W, H, F_PX, B_MM = 160, 120, 150.0, 25.0


class ConstantBackend:
    name = identity = "constant"
    lr_sigma_px = 1.0

    def __init__(self, d_px: float):
        self.d_px = d_px

    def disparity(self, left, right, max_disp=256):
        return np.full(left.shape[:2], self.d_px, np.float32), np.ones(left.shape[:2], np.float32)


def ideal_geometry() -> Geometry:
    """A rectified rig (no distortion, no rotation): the rectified images are the originals."""
    K = np.array([[F_PX, 0, (W - 1) / 2], [0, F_PX, (H - 1) / 2], [0, 0, 1]])
    P1 = np.hstack([K, np.zeros((3, 1))])
    maps = {}
    for side in ("left", "right"):
        m1, m2 = cv2.initUndistortRectifyMap(K, np.zeros(5), np.eye(3), K, (W, H), cv2.CV_16SC2)
        maps[f"{side}_map1"], maps[f"{side}_map2"] = m1, m2
    P2 = P1.copy()
    P2[0, 3] = -F_PX * B_MM
    calib = {"image_size": [W, H], "rectified_size": [W, H], "calib_scale": 1.0, "baseline_mm": B_MM,
             "K_left": K, "D_left": [0.0] * 5, "K_right": K, "D_right": [0.0] * 5, "R": np.eye(3), "T": [-B_MM, 0.0, 0.0],
             "R1": np.eye(3), "R2": np.eye(3), "P1": P1, "P2": P2, "Q": np.eye(4)}
    return Geometry(StereoCalibration.from_dict(calib), maps)


def inputs(user_mask=None) -> PairInputs:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    dp = rng.integers(1024, 16383, (H // 2, W // 2), dtype=np.uint16)
    return PairInputs("0001", img, img.copy(), dp, dp.copy(), user_mask)


@pytest.mark.parametrize("method", ["exact", "sign"])
def test_a_constant_disparity_gives_a_fronto_parallel_plane(method):
    d = 5.0
    gt = GtConfig(crop_px=8, backproject=method, row_align=False, min_texture=0.0, match_detail=False)  # the scale fixed
    result = ground_truth(inputs(), ideal_geometry(), ConstantBackend(d), gt)
    s = result.sample
    assert s["rgb"].shape == (H // 2 - 8, W // 2 - 8, 3) and s["dp_left"].shape == (H // 2 - 8, W // 2 - 8)
    assert np.array_equal(s["dp_left"], inputs().dp_left[4:-4, 4:-4])  # DP views cropped, never warped
    m = s["mask"] > 0
    assert m.mean() > 0.95 and result.valid_fraction == pytest.approx(m.mean())
    # Z = f·B/d along the (unrotated) optical axis
    assert np.allclose(s["inv_depth"][m], d / (F_PX * B_MM / 1000.0), rtol=1e-4)
    assert np.allclose(s["disparity"][m], d, atol=1e-4)
    assert result.K_out[0, 0] == pytest.approx(F_PX / 2) and result.crop_xy == (4, 4)


def test_the_user_mask_excludes_its_pixels():
    mask = np.zeros((H, W), bool)
    mask[:, : W // 2] = True
    gt = GtConfig(crop_px=8, row_align=False, min_texture=0.0)
    s = ground_truth(inputs(mask), ideal_geometry(), ConstantBackend(5.0), gt).sample
    half = s["mask"].shape[1] // 2
    assert not s["mask"][:, : half - 1].any() and s["mask"][:, half + 1 :].mean() > 0.95
