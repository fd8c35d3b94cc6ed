"""The learned error model of build-gt's mask: features, network, training, file, selection."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcdp_capture.config import GtConfig
from dcdp_capture.errors import DcdpError
from dcdp_capture.gt.confidence import confident_mask
from dcdp_capture.gt.error_model import (
    FEATURES,
    LR_CAP_PX,
    SHIPPED_FILE,
    ErrorNet,
    error_features,
    error_model_for,
    fit_error_net,
    load_error_model,
    save_error_model,
)


def _textured_pair(shift: int, h: int = 48, w: int = 96):
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    right = np.roll(left, -shift, axis=1)  # x_right = x_left - shift
    return left, right


def test_features_follow_the_match():
    left, right = _textured_pair(4)
    lr = np.zeros(left.shape[:2], np.float32)
    lr[:, :4] = np.inf  # off-image: no match in the right view
    right_d = error_features(left, right, np.full(lr.shape, 4.0, np.float32), lr)
    wrong_d = error_features(left, right, np.full(lr.shape, 9.0, np.float32), lr)
    assert right_d.shape == (len(FEATURES), *lr.shape) and right_d.dtype == np.float32
    inner = (slice(None), slice(8, None))
    photometric = FEATURES.index("log1p_photometric_residual")
    assert right_d[photometric][inner].max() < 1e-3 < wrong_d[photometric][inner].mean()
    lr_f = FEATURES.index("log1p_lr_px")
    assert np.allclose(right_d[lr_f][:, :4], np.log1p(LR_CAP_PX)) and np.all(right_d[lr_f][:, 4:] == 0)
    assert np.all(right_d[FEATURES.index("log1p_disparity_range5_px")] == 0)  # a constant disparity


def test_distance_to_texture_grows_into_a_uniform_area():
    left, right = _textured_pair(2)
    left[:, 40:] = 128  # uniform right part
    f = error_features(left, right, np.full(left.shape[:2], 2.0, np.float32), np.zeros(left.shape[:2], np.float32))
    dist = np.expm1(f[FEATURES.index("log1p_dist_to_texture_px")])
    assert dist[:, :30].max() == 0 and dist[24, 90] > dist[24, 60] > 10


def test_features_check_shapes():
    left, right = _textured_pair(2)
    with pytest.raises(ValueError, match="must match"):
        error_features(left, right, np.zeros((10, 10), np.float32), np.zeros((10, 10), np.float32))
    with pytest.raises(ValueError, match="expects"):
        ErrorNet()(torch.zeros(1, 3, 16, 16))


def test_fit_learns_where_errors_are_and_is_seeded():
    """Errors where the (synthetic) left-right feature is high: the fitted net must rank those pixels higher."""
    rng = np.random.default_rng(1)
    feats, errs = [], []
    for _ in range(3):
        f = rng.normal(0, 0.3, (len(FEATURES), 64, 64)).astype(np.float32)
        bad = np.zeros((64, 64), bool)
        bad[:, 32:] = True
        f[0][bad] += 2.0
        e = np.where(bad, 5.0, 0.2).astype(np.float32)
        e[:4] = np.nan  # no truth: ignored
        feats.append(f)
        errs.append(e)
    net = fit_error_net(feats, errs, steps=120, crop=48, batch=4, seed=3)
    with torch.no_grad():
        p = torch.sigmoid(net(torch.from_numpy(feats[0])[None]))[0, 0].numpy()
    assert p[:, 40:].mean() > 0.8 and p[:, :24].mean() < 0.2
    again = fit_error_net(feats, errs, steps=120, crop=48, batch=4, seed=3)
    for a, b in zip(net.state_dict().values(), again.state_dict().values()):
        assert torch.equal(a, b)


def test_file_round_trip_and_bad_files(tmp_path):
    net = ErrorNet()
    path = tmp_path / "e.pt"
    save_error_model(path, net, "dcdp-stereo-xs:sha256:abc", {"seeds": [11]})
    model = load_error_model(path)
    assert model.stereo_identity == "dcdp-stereo-xs:sha256:abc" and model.meta == {"seeds": [11]}
    assert model.identity.startswith("gt-error:sha256:")
    left, right = _textured_pair(3)
    d, lr = np.full(left.shape[:2], 3.0, np.float32), np.zeros(left.shape[:2], np.float32)
    with torch.no_grad():
        expect = torch.sigmoid(net(torch.from_numpy(error_features(left, right, d, lr))[None]))[0, 0].numpy()
    assert np.allclose(model.probability(left, right, d, lr), expect, atol=1e-6)
    (tmp_path / "x.pt").write_bytes(b"not a model")
    with pytest.raises(DcdpError, match="cannot read"):
        load_error_model(tmp_path / "x.pt")
    torch.save({"kind": "something else"}, tmp_path / "y.pt")
    with pytest.raises(DcdpError, match="not a dcdp error model"):
        load_error_model(tmp_path / "y.pt")


def test_shipped_model_goes_with_the_shipped_network_only():
    from dcdp_capture.stereo.backends import get_backend

    assert SHIPPED_FILE.is_file()
    shipped = get_backend("shipped")
    model = error_model_for(shipped, "learned")
    assert model is not None and model.stereo_identity == shipped.identity
    assert error_model_for(shipped, "lr") is None
    assert error_model_for(get_backend("sgbm"), "learned") is None
    assert error_model_for(get_backend("shipped", iters=(4, 2, 0)), "learned") is None  # other outputs, other errors


def test_confident_mask_uses_the_error_probability():
    img = np.zeros((8, 8), np.uint8)  # no texture at all: the left-right rule would need max_lr_px
    conf = np.full((8, 8), np.exp(-5.0), np.float32)  # 5 px disagreement: the left-right rule drops everything
    p = np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8)
    gt = GtConfig(max_error_prob=0.25)
    soft, trusted = confident_mask(conf, img, gt, scale=1.0, lr_sigma_px=1.0, error_prob=p)
    assert np.array_equal(trusted, p <= 0.25) and np.allclose(soft, 1 - p)
    _, lr_only = confident_mask(conf, img, gt, scale=1.0, lr_sigma_px=1.0)
    assert not lr_only.any()
