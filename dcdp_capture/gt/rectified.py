"""Stereo on one rectified pair, as build-gt runs it: row alignment, stereo scale, backend, trust mask.

This is the stage build-gt and ``dcdp disparity --mask`` share (gt/pair.py calls it for every scene
pair; the CLI calls it on any rectified pair a user brings):

    rectified left, right (H, W[, 3]) full resolution
      -> residual row offset measured and taken out of the right view (gt/row_align.py, [gt] row_align)
      -> both views resized to the stereo scale s (:func:`stereo_scale`)
      -> backend.disparity at s -> (disparity, confidence) at s
      -> trusted pixels by the [gt] rules (gt/confidence.py)
      -> disparity / s on the full rectified grid (bilinear where smooth, nearest across edges)

Nothing here reads a file: inputs are arrays and a :class:`~dcdp_capture.config.GtConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..config import GtConfig
from ..errors import DcdpError
from ..stereo.backends import DisparityBackend, SgbmBackend, get_backend
from ..stereo.texture import grey
from .confidence import confident_mask
from .row_align import RowOffset, align_right_rows, measure_row_offset


def gt_backend(gt: GtConfig, model: str | None = None, device: str = "cpu", iters: tuple[int, ...] | None = None) -> DisparityBackend:
    """The backend ``gt`` describes: ``model`` (default [gt] stereo_model) with a network's checks
    ([gt] flip_check, check_half_level; fused's min_texture), as build-gt and ``dcdp disparity`` run it."""
    return get_backend(model or gt.stereo_model, device, iters, flip_check=gt.flip_check, check_half_level=gt.check_half_level,
                       min_texture=gt.min_texture)


@dataclass(frozen=True)
class RectifiedStereo:
    """Stereo of one rectified pair; full-grid arrays are (H, W) of the rectified input."""

    disparity: np.ndarray  # float32 full-resolution px, x_right = x_left - d
    trusted: np.ndarray  # bool, the [gt] trust rules
    confidence: np.ndarray  # float32 in [0, 1], the backend's damped where texture is weak
    disp_small: np.ndarray  # float32 at the stereo scale, stereo-scale px (what the backend returned)
    conf_small: np.ndarray
    scale: float
    max_disp_small_px: int
    row_offset: RowOffset | None  # None when [gt] row_align is off
    detail_raised: bool = False  # [gt] match_detail raised the scale above the size rule's

    @property
    def trusted_fraction(self) -> float:
        return float(self.trusted.mean())


def is_learned(backend: DisparityBackend) -> bool:
    """Whether the backend is a network (or has one: fused), whose training renders [gt] match_detail matches."""
    return not isinstance(backend, SgbmBackend)


def stereo_scale(gt: GtConfig, rect_size: tuple[int, int]) -> float:
    """Resolution factor of the stereo run for a (w, h) rectified image.

    ``[gt] stereo_scale``, raised toward ``stereo_max_scale`` while the stereo image stays within
    ``stereo_max_mpx`` megapixels: s = max(stereo_scale, min(stereo_max_scale, sqrt(max_mpx / MP)));
    0 MP switches the raise off.

    The budget's default, 3 MP, is what the default 0.5 gives a 12 MP phone image, so a 12 MP
    session runs at 0.5 and a smaller one at up to full resolution (a 1280x960 one at 1.0: its
    error in full-resolution px is then not doubled by the upsampling).
    """
    s = gt.stereo_scale
    if gt.stereo_max_mpx > 0:
        w, h = rect_size
        s = max(s, min(gt.stereo_max_scale, math.sqrt(gt.stereo_max_mpx * 1e6 / (w * h))))
    return s


# The share of the gradient energy in the finest octave (fine_octave_share) of the stereo network's
# training images: the mean over 16 renders of each of its six families at 480x320 (seeds from 2,000,000;
# `python tools/bench_stereo.py --detail-ref`, 2026-12-23: 0.5588, the families 0.507-0.583).
TRAINING_FINE_SHARE = 0.5588
DETAIL_FACTORS = (1.0, 1.25, 1.5, 1.75, 2.0)


def fine_octave_share(img: np.ndarray) -> float:
    """How much of an image's detail sits at the pixel scale: the share of its gradient energy (Sobel)
    that one octave of blur removes, 1 - E|grad pyrUp(pyrDown(g))|^2 / E|grad g|^2 (0 for a flat image).

    Contrast-free, so it compares a real pair with the synthetic training renders: a sharp photo is
    0.7-0.8, the training families ~0.56, a soft rendering ~0.5.
    """
    g = grey(img).astype(np.float32)
    h, w = (g.shape[0] // 2) * 2, (g.shape[1] // 2) * 2
    g = g[:h, :w]

    def energy(a: np.ndarray) -> float:
        return float(np.mean(cv2.Sobel(a, cv2.CV_32F, 1, 0) ** 2 + cv2.Sobel(a, cv2.CV_32F, 0, 1) ** 2))

    full = energy(g)
    return 0.0 if full <= 0 else 1.0 - energy(cv2.pyrUp(cv2.pyrDown(g))) / full


def detail_factor(img: np.ndarray, reference: float = TRAINING_FINE_SHARE) -> float:
    """The smallest of DETAIL_FACTORS by which enlarging ``img`` (as to_stereo_scale does) brings its
    fine-octave share down to ``reference``; the largest when none does."""
    gray = grey(img)
    for f in DETAIL_FACTORS:
        if fine_octave_share(to_stereo_scale(gray, f)) <= reference:
            return f
    return DETAIL_FACTORS[-1]


def detail_scale(gt: GtConfig, rect_left: np.ndarray, scale: float) -> float:
    """``scale`` raised by the left view's detail factor ([gt] match_detail), within ``stereo_max_mpx`` (0: not raised).

    Why: the network's features have the pixel scale of its training renders; a pair sharper per
    pixel than those loses its thin structures (on the real Middlebury pairs the network at 2x errs a
    third less), while enlarging a softer one only blurs it further (the simulated pilots lose at 1.56x).
    """
    if gt.stereo_max_mpx <= 0:  # 0 MP: the scale is stereo_scale, raised by neither rule
        return scale
    h, w = rect_left.shape[:2]
    cap = math.sqrt(gt.stereo_max_mpx * 1e6 / (w * h))
    if cap <= scale:  # no room in the budget (a 12 MP session at 0.5): not worth measuring
        return scale
    return max(scale, min(scale * detail_factor(to_stereo_scale(rect_left, scale)), cap))


def upsample_disparity(disp_small: np.ndarray, size: tuple[int, int], scale: float) -> np.ndarray:
    """Back to full rectified resolution (w, h): positions by the pixel-centre rule, values / scale.

    Bilinear where the neighbourhood is smooth, nearest across depth edges (no halfway depths).
    """
    if (disp_small.shape[1], disp_small.shape[0]) == size and scale == 1.0:
        return disp_small.astype(np.float32)
    interp = cv2.INTER_AREA if scale > 1 else cv2.INTER_LINEAR  # scale > 1: the stereo image was larger
    lin = cv2.resize(disp_small, size, interpolation=interp)
    near = cv2.resize(disp_small, size, interpolation=cv2.INTER_NEAREST)
    k = np.ones((3, 3), np.uint8)
    spread = cv2.resize(cv2.dilate(disp_small, k) - cv2.erode(disp_small, k), size, interpolation=cv2.INTER_NEAREST)
    return (np.where(spread <= 1.0, lin, near) / scale).astype(np.float32)


def to_stereo_scale(img: np.ndarray, scale: float) -> np.ndarray:
    """(H, W[, C]) image resized by ``scale`` (area when shrinking, cubic when enlarging)."""
    if scale == 1.0:
        return img
    h, w = img.shape[:2]
    size = (max(16, round(w * scale)), max(16, round(h * scale)))
    return cv2.resize(img, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC)


@dataclass(frozen=True)
class StereoInputs:
    """A rectified pair as the backend sees it: rows aligned, at the stereo scale."""

    left: np.ndarray  # (h, w[, 3]) at the stereo scale
    right: np.ndarray
    scale: float
    max_disp: int  # search range at the stereo scale, a multiple of 16
    full_size: tuple[int, int]  # (W, H) of the rectified input
    row_offset: RowOffset | None
    detail_raised: bool = False  # [gt] match_detail raised the scale above the size rule's


def stereo_inputs(
    rect_left: np.ndarray, rect_right: np.ndarray, gt: GtConfig, *, max_disp_px: float, row_align_scale: float = 0.5,
    learned: bool = True,
) -> StereoInputs:
    """Row alignment ([gt] row_align) and the stereo scale, as build-gt applies them to a rectified pair.

    ``max_disp_px``: the largest disparity to search, in full-resolution px (the search at the stereo
    scale is a multiple of 16 covering it). ``row_align_scale``: resolution of the row-offset matching.
    ``learned``: the backend is a network, so [gt] match_detail applies (it matches the network's
    training renders; SGBM runs at the size rule's scale: enlarged, it only loses).
    """
    if rect_left.shape[:2] != rect_right.shape[:2]:
        h, w = rect_left.shape[:2]
        raise DcdpError(f"left and right images differ in size ({w}x{h} vs {rect_right.shape[1]}x{rect_right.shape[0]}).")
    size = (rect_left.shape[1], rect_left.shape[0])
    row_offset = None
    if gt.row_align:  # the rows a rig leaves misaligned, taken out before stereo (gt/row_align.py)
        row_offset = measure_row_offset(rect_left, rect_right, gt.row_align_min_px, scale=row_align_scale)
        rect_right = align_right_rows(rect_right, row_offset)
    by_size = stereo_scale(gt, size)
    s = detail_scale(gt, rect_left, by_size) if gt.match_detail and learned else by_size
    max_disp = max(16, int(math.ceil(max_disp_px * s / 16.0)) * 16)
    return StereoInputs(to_stereo_scale(rect_left, s), to_stereo_scale(rect_right, s), s, max_disp, size, row_offset,
                        detail_raised=s > by_size)


def rectified_stereo(
    rect_left: np.ndarray,
    rect_right: np.ndarray,
    backend: DisparityBackend,
    gt: GtConfig,
    *,
    max_disp_px: float,
    row_align_scale: float = 0.5,
) -> RectifiedStereo:
    """Disparity and trust mask of a rectified pair (H, W[, 3]) by build-gt's rules (module docstring);
    arguments as :func:`stereo_inputs`."""
    inputs = stereo_inputs(rect_left, rect_right, gt, max_disp_px=max_disp_px, row_align_scale=row_align_scale,
                           learned=is_learned(backend))
    return stereo_on(inputs, backend, gt)


def stereo_on(inputs: StereoInputs, backend: DisparityBackend, gt: GtConfig) -> RectifiedStereo:
    """The backend on prepared inputs, its trust mask, and the disparity back on the full rectified grid."""
    s, size = inputs.scale, inputs.full_size
    disp_small, conf_backend = backend.disparity(inputs.left, inputs.right, inputs.max_disp)
    conf_small, trusted_small = confident_mask(conf_backend, inputs.left, gt, scale=s, lr_sigma_px=backend.lr_sigma_px)
    disp = upsample_disparity(disp_small.astype(np.float32), size, s)
    near = cv2.INTER_NEAREST
    trusted = cv2.resize(trusted_small.astype(np.uint8), size, interpolation=near) > 0
    return RectifiedStereo(disparity=disp, trusted=trusted, confidence=cv2.resize(conf_small, size, interpolation=near),
                           disp_small=disp_small.astype(np.float32), conf_small=conf_small, scale=s,
                           max_disp_small_px=inputs.max_disp, row_offset=inputs.row_offset, detail_raised=inputs.detail_raised)
