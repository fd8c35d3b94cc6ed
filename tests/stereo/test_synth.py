"""Procedural pairs on the simulator's renderer: exact disparity, occlusion mask, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from dcdp_capture.errors import DcdpError
from dcdp_capture.sim.camera import Camera
from dcdp_capture.sim.render import Scene, render
from dcdp_capture.stereo.synth import FAMILIES, NEAR_DISP_FRAC, TRAIN_FAMILIES, SynthSource, render_pair, scene_description


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_renders_a_complete_pair(family):
    p = render_pair(3, family, (64, 48), supersample=1, texel_size=64)
    assert p.left.shape == p.right.shape == (48, 64, 3) and p.left.dtype == np.uint8
    assert p.disp.shape == (48, 64) and p.disp.dtype == np.float32 and np.isfinite(p.disp).all()
    assert p.valid.all() and p.nonocc.mean() > 0.5 and (p.disp[p.valid] > 0).all()


def test_disparity_is_the_exact_reprojection():
    size, seed = (64, 48), 5
    p = render_pair(seed, "thin", size, supersample=1, texel_size=64)
    f, b = p.meta["f_px"], p.meta["baseline_m"]
    K = np.array([[f, 0, 31.5], [0, f, 23.5], [0, 0, 1.0]])
    depth = f * b / p.disp  # the renderer's depth, recovered from d = f B / Z
    ys, xs = np.mgrid[0:48, 0:64].astype(np.float64)
    X = np.stack([(xs - 31.5) / f * depth, (ys - 23.5) / f * depth, depth], axis=-1).reshape(-1, 3)
    uv = Camera(K, t=np.array([-b, 0.0, 0.0])).project(X).reshape(48, 64, 2)
    np.testing.assert_allclose(uv[..., 0], xs - p.disp, atol=1e-4)  # x_right = x_left - d
    np.testing.assert_allclose(uv[..., 1], ys, atol=1e-6)  # rectified: same row
    # where the mask says visible, the right camera's own render hits the same surface
    desc, _ = scene_description(seed, "thin", size, f)
    scene = Scene.from_desc(desc, texel_size=64)
    ids_l = render(scene, Camera(K), size, 1, shade=False).surface_id
    ids_r = render(scene, Camera(K, t=np.array([-b, 0.0, 0.0])), size, 1, shade=False).surface_id
    xr = np.clip(np.round(xs - p.disp).astype(int), 0, 63)
    same = ids_r[ys.astype(int), xr] == ids_l
    assert same[p.nonocc].mean() > 0.97


def test_render_is_deterministic():
    a = render_pair(9, "planes", (48, 32), supersample=1, texel_size=64)
    b = render_pair(9, "planes", (48, 32), supersample=1, texel_size=64)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.disp, b.disp)


def test_near_disp_frac_sets_the_nearest_disparity_and_defaults_unchanged():
    w = 96
    a = render_pair(4, "photo", (w, 64), supersample=1, texel_size=64)
    b = render_pair(4, "photo", (w, 64), supersample=1, texel_size=64, near_disp_frac=NEAR_DISP_FRAC)
    assert np.array_equal(a.left, b.left)  # the default is the range the shipped data was rendered with
    small = render_pair(4, "photo", (w, 64), supersample=1, texel_size=64, near_disp_frac=(0.02, 0.03))
    large = render_pair(4, "photo", (w, 64), supersample=1, texel_size=64, near_disp_frac=(0.3, 0.35))
    assert small.disp.max() <= 0.03 * w + 1e-3 and large.disp.max() > 3 * small.disp.max()
    assert small.meta["near_disp_frac"] == [0.02, 0.03]


def test_synth_source_takes_a_near_disparity_range():
    src = SynthSource((96, 64), "photo@0.02,0.03", supersample=1)
    left, _, disp, _ = src.load(4)
    ref = render_pair(4, "photo", (96, 64), supersample=1, near_disp_frac=(0.02, 0.03))
    assert np.array_equal(disp, ref.disp) and disp.max() <= 0.03 * 96 + 1e-3
    assert SynthSource(options="@0.02,0.2").families == TRAIN_FAMILIES
    assert SynthSource(options="flat").near_disp_frac == NEAR_DISP_FRAC
    for bad in ("photo@0.3,0.1", "photo@0.2", "photo@a,b"):
        with pytest.raises(DcdpError, match="synth"):
            SynthSource(options=bad)


def test_clutter_has_many_small_parts_at_many_depths():
    desc, _ = scene_description(11, "clutter", (480, 320), 400.0)
    assert len(desc["surfaces"]) >= 1 + 2 + 40 + 15
    p = render_pair(11, "clutter", (160, 120), supersample=1, texel_size=64)
    assert len(np.unique(np.round(p.disp[p.valid]))) > 10  # not a few big planes


def test_flat_family_has_nearly_uniform_planes():
    """A flat scene's planes are mostly nearly uniform (two colours within 6 %, 30 % contrast or
    less); the other families have none such (their noise textures use far-apart colours)."""
    def flat_planes(family, seed):
        desc, _ = scene_description(seed, family, (480, 320), 400.0)
        out = []
        for s in desc["surfaces"][1:]:
            tex = s["texture"]
            if s.get("type") == "plane" and tex["kind"] == "noise":
                c0, c1 = (np.asarray(c) for c in tex["colors"])
                if np.all(c1 >= c0 - 1e-9) and np.all(c1 <= 1.06 * c0 + 1e-9):
                    assert tex["contrast"] <= 0.3
                    out.append(s)
        return out, len(desc["surfaces"]) - 1

    counts = [flat_planes("flat", seed) for seed in range(6)]
    assert sum(len(f) for f, _ in counts) > 0.3 * sum(n for _, n in counts)
    assert all(not flat_planes(fam, seed)[0] for fam in ("planes", "photo", "clutter") for seed in range(4))
    p = render_pair(6, "flat", (160, 120), supersample=1, texel_size=64)
    assert p.valid.all() and p.nonocc.mean() > 0.5
