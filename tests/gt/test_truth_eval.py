"""The truth side of the benchmark: which original-plane pixels no stereo can match."""

from __future__ import annotations

import numpy as np

from dcdp_capture.gt.build import load_geometry
from dcdp_capture.gt.truth_eval import right_view_unmatched


def test_unmatched_pixels_are_the_left_margin_and_occlusions(truth_session):
    g = load_geometry(truth_session)
    margin, occluded = right_view_unmatched(truth_session, "0001", g)
    h, w = margin.shape
    assert (w, h) == g.image_size and not (margin & occluded).any()
    assert 0 < occluded.mean() < 0.15  # near occluders hide some background from the right camera
    # the margin (points that land left of the right image) hugs the left border
    cols = np.flatnonzero(margin.any(axis=0))
    assert cols.size == 0 or cols.max() < w // 4
    # an occluded pixel lies just left of a nearer surface: its right neighbours are nearer (larger disparity)
    from dcdp_capture.sim import load_truth

    z = load_truth(truth_session).depth("0001")
    ys, xs = np.nonzero(occluded[:, : w - 30])
    nearer = []
    for y, x in zip(ys[::50], xs[::50]):
        right = z[y, x + 1 : x + 30]
        nearer.append(bool((right > 0).any() and right[right > 0].min() < 0.9 * z[y, x]))
    assert np.mean(nearer) > 0.9
