"""Procedural stereo training pairs, rendered by the simulator's ray caster (dcdp_capture.sim).

Each scene is a JSON-able description (planes and rods with noise textures, the renderer's
own primitives) seen by a rectified pinhole pair: left camera at the origin looking down +z,
right camera at (B, 0, 0), same K, no distortion. The renderer gives the left depth Z along
the optical axis at each pixel centre, so the ground truth is exact: d = f·B/Z (x_right =
x_left - d). Rendering the right view's depth too gives an exact occlusion mask.

Families (``FAMILIES``): training uses ``planes`` (slanted textured polygons at random depths),
``thin`` (plus rods and bars 1-6 px wide), ``weak`` (large weakly textured areas), ``photo``
(``planes`` and ``thin`` geometry textured mostly with crops of real photographs, sim.textures)
``clutter`` (photo textures on many small parts and short rods at many depths) and ``flat``
(``photo`` geometry where most planes and rods are nearly uniform, as painted walls, boards and boxes are:
their depth shows only at their outlines and in the shading);
``boxes`` (a floor, a wall and cuboids) and ``fence`` (repetitive bars before a wall) are
held out for the benchmark. Photometry differs between the views (gain, colour balance,
noise, blur) through sim.photometry, as two phones differ.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import DcdpError
from ..sim.camera import Camera
from ..sim.photometry import Photometry, auto_exposure, to_uint8
from ..sim.render import Scene, render
from ..sim.scenes import plane

TRAIN_FAMILIES = ("planes", "thin", "weak", "photo", "clutter", "flat")
HELDOUT_FAMILIES = ("boxes", "fence")
FAMILIES = TRAIN_FAMILIES + HELDOUT_FAMILIES


@dataclass
class SynthPair:
    left: np.ndarray  # (H, W, 3) uint8
    right: np.ndarray  # (H, W, 3) uint8
    disp: np.ndarray  # (H, W) float32, exact, 0 where invalid
    valid: np.ndarray  # (H, W) bool
    nonocc: np.ndarray  # (H, W) bool: valid and visible in the right view
    meta: dict[str, Any]


def _texture(rng, z: float, f: float, weak: float = 0.0, contrast: float = 1.0) -> dict:
    period_px = rng.uniform(40, 400)  # projected size of one texture tile
    c0, c1 = rng.uniform(0.02, 0.5, 3), rng.uniform(0.4, 0.95, 3)
    return {"kind": "noise", "seed": int(rng.integers(1 << 30)), "colors": [c0.tolist(), c1.tolist()],
            "period_m": float(period_px * z / f), "weak_fraction": float(weak), "contrast": float(contrast),
            "shapes": int(rng.integers(0, 40))}


def _flat_texture(rng, z: float, f: float) -> dict:
    """A nearly uniform surface: two colours within 6 % of each other at 5-30 % contrast."""
    base = rng.uniform(0.1, 0.8) * rng.uniform(0.7, 1.0, 3)
    return {"kind": "noise", "seed": int(rng.integers(1 << 30)), "colors": [base.tolist(), (base * rng.uniform(1.0, 1.06)).tolist()],
            "period_m": float(rng.uniform(40, 400) * z / f), "weak_fraction": 0.0, "contrast": float(rng.uniform(0.05, 0.3)),
            "shapes": int(rng.integers(0, 40))}


def _photo_texture(rng, z: float, f: float) -> dict:
    """A photo texture (80 %) or a noise one, for the ``photo`` family."""
    from ..sim.textures import PHOTOS

    if rng.uniform() < 0.2:
        return _texture(rng, z, f)
    period_px = rng.uniform(80, 600)
    c0, c1 = rng.uniform(0.02, 0.4, 3), rng.uniform(0.5, 0.95, 3)
    return {"kind": "photo", "image": PHOTOS[int(rng.integers(len(PHOTOS)))], "seed": int(rng.integers(1 << 30)),
            "period_m": float(period_px * z / f), "colors": [c0.tolist(), c1.tolist()],
            "gains": rng.uniform(0.7, 1.3, 3).tolist()}


def _axes(rng, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """In-plane axes of a plane whose normal is tilted up to max_tilt from the view axis."""
    from ..sim.camera import rotation_from_rvec

    tilt = np.deg2rad(rng.uniform(0, max_tilt_deg))
    phi = rng.uniform(0, 2 * np.pi)
    R = rotation_from_rvec([tilt * np.cos(phi), tilt * np.sin(phi), rng.uniform(-np.pi, np.pi)])
    return R[:, 0], R[:, 1]


def _polygon(rng, rx: float, ry: float) -> list[list[float]]:
    """A convex polygon: 3-8 points on an ellipse at sorted random angles."""
    k = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, k))
    return np.stack([rx * np.cos(ang), ry * np.sin(ang)], axis=1).tolist()


def _ray_point(rng, z, f, size) -> np.ndarray:
    """A random point at depth z whose projection lies in the view (or up to 10 % outside it)."""
    w, h = size
    x = rng.uniform(-0.1 * w, 1.1 * w)
    y = rng.uniform(-0.1 * h, 1.1 * h)
    return np.array([(x - (w - 1) / 2) * z / f, (y - (h - 1) / 2) * z / f, z])


NEAR_DISP_FRAC = (0.06, 0.35)  # disparity of the nearest depth, as a fraction of the width (uniform)


def scene_description(seed: int, family: str, size: tuple[int, int], f: float,
                      near_disp_frac: tuple[float, float] = NEAR_DISP_FRAC) -> tuple[dict, float]:
    """(scene description for sim.render.Scene.from_desc, baseline in metres)."""
    rng = np.random.default_rng(seed)
    w, h = size
    z_near = rng.uniform(0.3, 1.0)
    z_far = z_near * rng.uniform(3.0, 12.0)
    d_max = rng.uniform(*near_disp_frac) * w  # disparity of the nearest depth, px at this size
    baseline = d_max * z_near / f
    weak = family == "weak"
    photo = family in ("photo", "clutter", "flat")
    flat = family == "flat"
    surfaces: list[dict] = []
    half = 1.2 * z_far * max(w, h) / f  # the background covers the whole view
    u, v = _axes(rng, 35)
    surfaces.append(plane(0, [0, 0, z_far], u, v, [[-half, -half], [half, -half], [half, half], [-half, half]],
                           _photo_texture(rng, z_far, f) if photo else
                           _texture(rng, z_far, f, rng.uniform(0.3, 0.8) if weak else rng.uniform(0, 0.3))))

    def surface_texture(z: float, noise) -> dict:
        """A part's texture: nearly uniform (60 % in ``flat``), a photo (photo families) or ``noise()``.

        ``noise`` is called only when chosen, so each family draws from ``rng`` in the same order as ever.
        """
        if flat and rng.uniform() < 0.6:
            return _flat_texture(rng, z, f)
        return _photo_texture(rng, z, f) if photo else noise()

    def add_planes(n: int, max_tilt: float = 65.0, radius_frac: tuple[float, float] = (0.05, 0.35)) -> None:
        for _ in range(n):
            z = float(np.exp(rng.uniform(np.log(z_near), np.log(z_far * 0.9))))
            r = rng.uniform(*radius_frac) * w * z / f
            uu, vv = _axes(rng, max_tilt)
            tex = surface_texture(z, lambda: _texture(
                rng, z, f, rng.uniform(0.3, 0.9) if weak else rng.uniform(0, 0.2),
                rng.uniform(0.15, 0.6) if weak and rng.uniform() < 0.5 else 1.0))
            surfaces.append(plane(len(surfaces), _ray_point(rng, z, f, size), uu, vv,
                                   _polygon(rng, r, r * rng.uniform(0.3, 1.0)), tex))

    def add_rods(n: int, short: bool = False) -> None:
        """Rods and flat bars 1-6 px wide; across the view, or (short) 4-30 % of the width long."""
        for _ in range(n):
            z = float(np.exp(rng.uniform(np.log(z_near), np.log(z_far * 0.9))))
            p0 = _ray_point(rng, z, f, size)
            if short:
                ang = rng.uniform(0, 2 * np.pi)
                p1 = p0 + rng.uniform(0.04, 0.3) * w * z / f * np.array([np.cos(ang), np.sin(ang), rng.uniform(-0.5, 0.5)])
            else:
                p1 = _ray_point(rng, z * rng.uniform(0.8, 1.25), f, size)
            tex = surface_texture(z, lambda: _texture(rng, z, f))
            if rng.uniform() < 0.6:
                surfaces.append({"type": "rod", "id": len(surfaces), "p0": p0.tolist(), "p1": p1.tolist(),
                                 "radius_m": float(rng.uniform(0.5, 3.0) * z / f), "texture": tex})
            else:  # a flat bar
                axis = p1 - p0
                length = float(np.linalg.norm(axis))
                uu = axis / length
                vv = np.cross(uu, [0.0, 0.0, 1.0])
                vv /= np.linalg.norm(vv)
                wd = float(rng.uniform(1.0, 6.0) * z / f) / 2
                poly = [[-length / 2, -wd], [length / 2, -wd], [length / 2, wd], [-length / 2, wd]]
                surfaces.append(plane(len(surfaces), (p0 + p1) / 2, uu, vv, poly, tex))

    if family in ("planes", "weak", "thin", "photo", "flat"):
        add_planes(int(rng.integers(3, 10)))
    if family == "thin" or (family in ("photo", "flat") and rng.uniform() < 0.5):
        add_rods(int(rng.integers(4, 14)))
    if family == "clutter":  # many small parts at many depths, as in a workshop or a shelf (real scenes)
        add_planes(int(rng.integers(2, 6)))
        add_planes(int(rng.integers(40, 91)), radius_frac=(0.015, 0.08))
        add_rods(int(rng.integers(15, 41)), short=True)
    if family == "boxes":
        floor_y = z_near * rng.uniform(0.3, 0.8)  # the floor lies below the camera (image y grows downwards)
        big = 4 * z_far
        surfaces.append(plane(len(surfaces), [0, floor_y, z_far / 2], [1, 0, 0], [0, 0, 1],
                               [[-big, -big], [big, -big], [big, big], [-big, big]], _texture(rng, z_far / 2, f)))
        for _ in range(int(rng.integers(3, 7))):
            z = rng.uniform(z_near * 1.5, z_far * 0.7)
            s = rng.uniform(0.1, 0.3) * w * z / f
            c = np.array([rng.uniform(-0.4, 0.4) * w * z / f, floor_y - s / 2, z])
            rot = rng.uniform(-0.8, 0.8)
            ex, ez = np.array([np.cos(rot), 0, np.sin(rot)]), np.array([-np.sin(rot), 0, np.cos(rot)])
            ey = np.array([0.0, 1.0, 0.0])
            sq = [[-s / 2, -s / 2], [s / 2, -s / 2], [s / 2, s / 2], [-s / 2, s / 2]]
            tex = _texture(rng, z, f)
            for origin, a, b in ((c - ez * s / 2, ex, ey), (c + ez * s / 2, ex, ey), (c - ex * s / 2, ez, ey),
                                 (c + ex * s / 2, ez, ey), (c - ey * s / 2, ex, ez)):
                surfaces.append(plane(len(surfaces), origin, a, b, sq, tex))
    if family == "fence":
        z = rng.uniform(z_near, z_far * 0.5)
        pitch = rng.uniform(0.03, 0.12) * w * z / f
        bar = pitch * rng.uniform(0.2, 0.5)
        tex = _texture(rng, z, f)
        height = 1.2 * h * z / f
        n = int(1.4 * w * z / f / pitch) + 2
        for k in range(n):
            x = (k - n / 2) * pitch
            surfaces.append(plane(len(surfaces), [x, 0, z], [1, 0, 0], [0, 1, 0],
                                   [[-bar / 2, -height / 2], [bar / 2, -height / 2], [bar / 2, height / 2], [-bar / 2, height / 2]], tex))
        add_planes(int(rng.integers(1, 4)), max_tilt=40.0)
    light = {"direction": (rng.normal(size=3) * [0.5, 0.5, 0.2] + [0, 0.3, -1]).tolist(), "ambient": float(rng.uniform(0.3, 0.7))}
    return {"surfaces": surfaces, "light": light}, float(baseline)


def render_pair(seed: int, family: str = "planes", size: tuple[int, int] = (512, 384), supersample: int = 2,
                texel_size: int = 256, near_disp_frac: tuple[float, float] = NEAR_DISP_FRAC) -> SynthPair:
    """Render scene ``seed`` of ``family`` as a rectified pair of ``size`` (w, h) with exact disparity.

    ``near_disp_frac``: the range of the nearest depth's disparity, as a fraction of the width; the
    farthest is 3-12x further. The default makes scenes that fill the search range; a phone rig's
    pairs sit lower (2.5 cm baseline: ~6 % of the width at 0.3 m), and so does the real test pair.
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown synthetic family {family!r} (known: {', '.join(FAMILIES)})")
    rng = np.random.default_rng([seed, 7])
    w, h = size
    f = w / (2 * np.tan(np.deg2rad(rng.uniform(50, 80)) / 2))
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    desc, baseline = scene_description(seed, family, size, f, near_disp_frac)
    scene = Scene.from_desc(desc, texel_size=texel_size)
    left_cam = Camera(K)
    right_cam = Camera(K, t=np.array([-baseline, 0.0, 0.0]))  # centre at (B, 0, 0)
    rl = render(scene, left_cam, size, supersample)
    rr = render(scene, right_cam, size, supersample)
    valid = rl.depth > 0
    disp = np.where(valid, f * baseline / np.where(valid, rl.depth, 1.0), 0.0).astype(np.float32)
    # visible in the right view: the right view's own disparity at x - d agrees (within 1 px)
    xr = np.arange(w)[None, :] - disp
    inside = (xr >= 0) & (xr <= w - 1)
    disp_r = np.where(rr.depth > 0, f * baseline / np.where(rr.depth > 0, rr.depth, 1.0), 0.0)
    x0 = np.clip(np.floor(xr).astype(np.int64), 0, w - 1)
    t = np.clip(xr - x0, 0, 1)
    rows = np.arange(h)[:, None]
    dr = (1 - t) * disp_r[rows, x0] + t * disp_r[rows, np.clip(x0 + 1, 0, w - 1)]
    nonocc = valid & inside & (np.abs(dr - disp) < 1.0)
    exposure = auto_exposure(rl.radiance)
    photo_l = Photometry(gain=1.0, colour_balance=tuple(rng.uniform(0.95, 1.05, 3)))
    photo_r = Photometry(gain=float(rng.uniform(0.85, 1.15)), colour_balance=tuple(rng.uniform(0.9, 1.1, 3)),
                         full_well_e=float(rng.uniform(3000, 9000)))
    blur = float(rng.uniform(0.3, 1.0))
    left = to_uint8(rl.radiance, exposure, K, photo_l, blur_px=blur, noise=True, rng=rng)
    right = to_uint8(rr.radiance, exposure, K, photo_r, blur_px=blur * rng.uniform(0.8, 1.25), noise=True, rng=rng)
    meta = {"seed": seed, "family": family, "f_px": float(f), "baseline_m": baseline, "size": [w, h],
            "near_disp_frac": list(near_disp_frac)}
    return SynthPair(left, right, disp, valid, nonocc, meta)


def fraction_range(text: str) -> tuple[float, float]:
    """'LO,HI' with 0 < LO <= HI <= 1 -> (lo, hi); DcdpError otherwise."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise DcdpError(f"'{text}' is not a range; write it as LO,HI, e.g. 0.02,0.2.") from None
    if not 0 < lo <= hi <= 1:
        raise DcdpError(f"'{text}' must satisfy 0 < LO <= HI <= 1.")
    return lo, hi


class SynthSource:
    """Endless procedural training pairs (training families only); load(i) renders scene i.

    ``options``: ``FAMILY,...`` (default: TRAIN_FAMILIES), optionally followed by ``@LO,HI``, the
    nearest depth's disparity as a fraction of the width (default NEAR_DISP_FRAC), as in
    ``synth:clutter,flat@0.02,0.2`` or ``synth:@0.02,0.2``.
    """

    def __init__(self, size: tuple[int, int] = (512, 384), options: str | None = None, supersample: int = 2):
        self.size, self.supersample = tuple(size), supersample
        names, _, near = (options or "").partition("@")
        self.families = tuple(names.split(",")) if names else TRAIN_FAMILIES
        for fam in self.families:
            if fam not in FAMILIES:
                raise DcdpError(f"unknown synthetic family '{fam}' in --data synth:... (known: {', '.join(FAMILIES)}).")
        try:
            self.near_disp_frac = fraction_range(near) if near else NEAR_DISP_FRAC
        except DcdpError as exc:
            raise DcdpError(f"--data synth:...@{near}: {exc}") from None

    def __len__(self) -> int:
        return 1 << 31  # seeds; training seeds stay below the benchmark's (see tools/bench_stereo.py)

    def load(self, i: int):
        fam = self.families[i % len(self.families)]
        p = render_pair(i, fam, self.size, self.supersample, near_disp_frac=self.near_disp_frac)
        return p.left.astype(np.float32) / 255, p.right.astype(np.float32) / 255, p.disp, p.valid
