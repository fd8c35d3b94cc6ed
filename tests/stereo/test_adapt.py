"""Adapting the network to unlabelled pairs (stereo/adapt.py): proxy labels, batches, losses, resume."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcdp_capture.config import AdaptConfig
from dcdp_capture.stereo.adapt import (
    AdaptPair,
    adapt,
    make_adapt_batch,
    photometric_loss,
    proxy_labels,
    warp_right_to_left,
)
from dcdp_capture.stereo.model import create_model
from dcdp_capture.stereo.synth import render_pair

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def pair():
    p = render_pair(3, "photo", (160, 112), supersample=1)
    return p, p.left, p.right  # uint8 RGB


def test_proxy_labels_are_sgbms_consistent_matches(pair):
    p, left, right = pair
    proxy, valid = proxy_labels(left, right, 64)
    assert proxy.shape == valid.shape == (112, 160) and valid.dtype == bool
    assert 0.3 < valid.mean() < 1.0  # occlusions and the margin fail the check
    good = valid & p.valid
    assert np.median(np.abs(proxy - p.disp)[good]) < 0.5


def test_batches_are_a_pure_function_of_seed_and_step(pair):
    _, left, right = pair
    proxy, valid = proxy_labels(left, right, 64)
    pairs = [AdaptPair(left, right, proxy, valid)]
    cfg = AdaptConfig(batch=2, crop_w=96, crop_h=64)
    a, b, c = make_adapt_batch(pairs, cfg, 3), make_adapt_batch(pairs, cfg, 3), make_adapt_batch(pairs, cfg, 4)
    assert a["left"].shape == (2, 3, 64, 96) and a["proxy"].shape == a["valid"].shape == (2, 1, 64, 96)
    assert all(torch.equal(a[k], b[k]) for k in a) and not torch.equal(a["left"], c["left"])


def test_the_photometric_loss_is_lowest_at_the_true_disparity():
    rng = np.random.default_rng(0)
    right = torch.from_numpy(rng.uniform(0, 1, (1, 3, 32, 64)).astype(np.float32))
    right = torch.nn.functional.avg_pool2d(right, 3, 1, 1)
    true = torch.full((1, 1, 32, 64), 4.0)
    left, _ = warp_right_to_left(right, true)  # the left view a 4 px disparity would see
    losses = {d: photometric_loss(left, right, torch.full((1, 1, 32, 64), d)).item() for d in (2.0, 4.0, 6.0)}
    assert losses[4.0] < 1e-3 < min(losses[2.0], losses[6.0])


def test_adaptation_fits_the_proxies_and_resumes_exactly(pair, tmp_path):
    _, left, right = pair
    proxy, valid = proxy_labels(left, right, 64)
    pairs = [AdaptPair(left, right, proxy, valid)]
    cfg = AdaptConfig(steps=4, batch=1, crop_w=96, crop_h=64, lr=1e-3, photometric_weight=0.1, smoothness_weight=0.01)
    torch.manual_seed(0)
    start = create_model("dcdp-stereo-xs2", max_disp=64)
    straight = adapt(_copy(start), pairs, cfg, max_disp=64)
    # interrupted after 2 steps (the state is written every CKPT_EVERY steps and at the end), then resumed
    state = tmp_path / "state.pt"
    adapt(_copy(start), pairs, AdaptConfig(**{**cfg.__dict__, "steps": 2}), max_disp=64, state_path=state)
    said = []
    resumed = adapt(_copy(start), pairs, cfg, max_disp=64, state_path=state, progress=said.append)
    assert "resuming at step 2/4" in said[0]
    for (k, a), b in zip(straight.state_dict().items(), resumed.state_dict().values()):
        assert torch.allclose(a, b, atol=1e-6), k
    assert not torch.equal(next(iter(start.state_dict().values())), next(iter(straight.state_dict().values())))


def test_adaptation_lowers_the_proxy_error(pair):
    from dcdp_capture.stereo.infer import predict

    _, left, right = pair
    proxy, valid = proxy_labels(left, right, 64)
    torch.manual_seed(0)
    model = create_model("dcdp-stereo-xs", max_disp=64)
    before = np.abs(predict(model, left, right, 64, confidence=False)[0] - proxy)[valid].mean()
    adapt(model, [AdaptPair(left, right, proxy, valid)], AdaptConfig(steps=30, batch=2, crop_w=96, crop_h=64, lr=2e-3),
          max_disp=64)
    after = np.abs(predict(model, left, right, 64, confidence=False)[0] - proxy)[valid].mean()
    assert after < 0.7 * before


def _copy(model):
    import copy

    return copy.deepcopy(model)
