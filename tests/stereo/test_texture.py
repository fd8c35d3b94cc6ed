"""Local texture (stereo/texture.py): the grey-level contrast build-gt and fused both test."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.stereo.texture import grey, texture_strength


def test_a_flat_image_has_no_texture_and_a_step_has_it_near_the_step_only():
    flat = np.full((20, 30), 128, np.uint8)
    assert texture_strength(flat).max() == pytest.approx(0.0, abs=1e-3)
    step = flat.copy()
    step[:, 15:] = 148  # a 20-level edge
    t = texture_strength(step)
    assert t.shape == (20, 30) and t.dtype == np.float32
    assert t[10, 15] == pytest.approx(np.sqrt(np.var([128] * 21 + [148] * 28)), rel=1e-4)  # 3 of 7 columns left of it
    assert t[10, :11].max() < 1e-3 and t[10, 19:].max() < 1e-3  # farther than 3 px: flat again


def test_grey_takes_rgb_or_passes_grey_through():
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 1] = 200
    g = grey(rgb)
    assert g.shape == (4, 5) and g.dtype == np.uint8 and 100 < int(g[0, 0]) < 130  # green's weight 0.587
    two_d = np.arange(20, dtype=np.uint8).reshape(4, 5)
    assert grey(two_d) is two_d
