"""metrics.py against the behaviour of google-research dual_pixels/eval/get_metrics.py."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.difuse.metrics import (
    MetricsError,
    aiwe1,
    aiwe2,
    dp_metrics,
    mean_metrics,
    one_minus_srcc,
    weighted_affine_fit,
)


def _scene(h=12, w=10, seed=0):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.2, 2.0, (h, w))
    conf = rng.uniform(0.1, 1.0, (h, w))
    return rng, gt, conf


def test_negated_affine_prediction_with_a_zero_confidence_outlier_scores_zero():
    # the check: pred = -3 gt + 2, one wild pixel with confidence 0. The outlier sits
    # at the smallest gt, so its rank (largest prediction) is consistent with the others
    _, gt, conf = _scene()
    pred = -3 * gt + 2
    i = np.unravel_index(np.argmin(gt), gt.shape)
    pred[i] = 1e6
    conf[i] = 0.0
    m = dp_metrics(pred, gt, conf)
    assert set(m) == {"aiwe1", "aiwe2", "one_minus_srcc"}
    assert m["aiwe1"] < 1e-9 and m["aiwe2"] < 1e-9 and abs(m["one_minus_srcc"]) < 1e-12


def test_ranks_count_zero_confidence_pixels_as_the_reference_does():
    # the reference ranks all pixels before weighting: an outlier that breaks the order
    # leaves AIWE at 0 but shifts the ranks of the pixels it jumps over
    _, gt, conf = _scene()
    pred = -3 * gt + 2
    # at the median gt: the outlier's rank (smallest of -pred) shifts the ranks of the pixels
    # above the median in gt, but of all pixels in -pred, so the ranks stop being affine
    i = np.unravel_index(np.argsort(gt, axis=None)[gt.size // 2], gt.shape)
    pred[i] = 1e6
    conf[i] = 0.0
    m = dp_metrics(pred, gt, conf)
    assert m["aiwe1"] < 1e-9 and m["aiwe2"] < 1e-9
    assert 0 < m["one_minus_srcc"] < 0.05


def test_aiwe2_by_hand():
    # x = [0, 1, 2], y = [0, 1, 3]: a = 1.5, b = -1/6, r = [-1/6, 1/3, -1/6], RMS = sqrt(1/18)
    x, y, c = np.array([0.0, 1, 2]), np.array([0.0, 1, 3]), np.ones(3)
    a, b = weighted_affine_fit(x, y, c)
    assert a == pytest.approx(1.5) and b == pytest.approx(-1 / 6)
    assert aiwe2(x, y, c) == pytest.approx(np.sqrt(1 / 18))
    # confidence weighs the pixels: all weight on two points fits them exactly
    assert aiwe2(x, y, np.array([1.0, 1.0, 0.0])) == pytest.approx(0.0, abs=1e-12)


def test_aiwe1_follows_five_irls_steps():
    # independent of lstsq: 2x2 weighted normal equations solved by Cramer's rule
    rng, gt, conf = _scene(seed=3)
    pred = 0.5 * gt + 0.1 + rng.normal(0, 0.05, gt.shape)
    pred[0, 0] += 3.0  # one confident outlier: the L1 fit should barely notice it
    x, y, c = pred.ravel(), gt.ravel(), conf.ravel()
    w = np.ones_like(c)
    for _ in range(5):
        cw = c * w
        sxx, sx, s1 = (cw * x * x).sum(), (cw * x).sum(), cw.sum()
        sxy, sy = (cw * x * y).sum(), (cw * y).sum()
        det = sxx * s1 - sx * sx
        a, b = (sxy * s1 - sx * sy) / det, (sxx * sy - sx * sxy) / det
        r = np.abs(a * x + b - y)
        w = 1 / np.maximum(1e-3, r)
    expected = (c * r).sum() / c.sum()
    assert aiwe1(pred, gt, conf) == pytest.approx(expected, rel=1e-9)
    # the robust fit beats the least-squares one on this data
    assert aiwe1(pred, gt, conf) < aiwe2(pred, gt, conf)


def test_spearman_by_hand():
    # ranks x = [0, 1, 2, 3], y = [0, 2, 1, 3]: ρ = 1 - 6·Σd²/(n(n²-1)) = 0.8
    pred, gt = np.array([1.0, 2, 3, 4]), np.array([1.0, 3, 2, 4])
    assert one_minus_srcc(pred, gt, np.ones(4)) == pytest.approx(0.2)
    assert one_minus_srcc(-pred, gt, np.ones(4)) == pytest.approx(0.2)  # sign does not matter
    # weights [1, 1, 0, 1] over the same ranks: cov = 13/9, var_x = var_y = 14/9 -> ρ = 13/14
    assert one_minus_srcc(pred, gt, np.array([1.0, 1, 0, 1])) == pytest.approx(1 / 14)


def test_invariances():
    rng, gt, conf = _scene(seed=5)
    pred = gt ** 0.5 + rng.normal(0, 0.02, gt.shape)
    m = dp_metrics(pred, gt, conf)
    affine = dp_metrics(-4.0 * pred + 9.0, gt, conf)
    assert affine["aiwe1"] == pytest.approx(m["aiwe1"], rel=1e-6)
    assert affine["aiwe2"] == pytest.approx(m["aiwe2"], rel=1e-6)
    # ranks only: any strictly monotone map of the prediction gives the same 1 - |ρs|
    assert dp_metrics(np.exp(-3 * pred), gt, conf)["one_minus_srcc"] == pytest.approx(m["one_minus_srcc"])
    # a constant confidence scale changes nothing
    assert dp_metrics(pred, gt, 7 * conf) == pytest.approx(m)


def test_center_crop_as_the_reference():
    _, gt, conf = _scene(h=10, w=9)
    pred = gt.copy()
    pred[0, :] = 50.0  # only outside the centre crop
    assert dp_metrics(pred, gt, conf, crop=(6, 5))["aiwe2"] < 1e-9
    assert dp_metrics(pred, gt, conf)["aiwe2"] > 0.1


def test_bad_inputs_fail_clearly():
    _, gt, conf = _scene()
    with pytest.raises(MetricsError, match="differ in shape"):
        dp_metrics(gt[:, :-1], gt, conf)
    with pytest.raises(MetricsError, match="positive sum"):
        dp_metrics(gt, gt, np.zeros_like(conf))
    bad = gt.copy()
    bad[2, 2] = np.nan
    with pytest.raises(MetricsError, match="NaN"):
        dp_metrics(bad, gt, conf)
    gt_hole = gt.copy()
    gt_hole[1, 1], conf[1, 1] = np.inf, 0.0  # unknown ground truth with zero confidence is fine
    assert np.isfinite(dp_metrics(gt, gt_hole, conf)["aiwe1"])


def test_mean_metrics():
    ms = [{"aiwe1": 1.0, "aiwe2": 2.0, "one_minus_srcc": 0.1}, {"aiwe1": 3.0, "aiwe2": 4.0, "one_minus_srcc": 0.3}]
    assert mean_metrics(ms) == pytest.approx({"aiwe1": 2.0, "aiwe2": 3.0, "one_minus_srcc": 0.2})
    with pytest.raises(MetricsError):
        mean_metrics([])
