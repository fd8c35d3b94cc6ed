"""Checkerboard corners of calibration pairs, at the calibration scale.

Each image is read in grey, resized by the calibration scale with ``cv2.INTER_AREA`` (so the
pixel-centre rule of docs/design.md holds: x_small = (x_full + 0.5)·s − 0.5), and searched with
``findChessboardCornersSB``; where that fails, the classic ``findChessboardCorners`` refined by
``cornerSubPix``. A pair is usable only when both sides are found; otherwise it is rejected
with the reason. Pairs are processed in parallel threads (OpenCV releases the GIL).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np

from ..config import BoardConfig
from ..errors import DcdpError
from ..imageio import read_image

SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3)


@dataclass
class SideCorners:
    """Corners of one image. ``corners`` is (N, 2) float32 at the calibration scale, or None."""

    path: str
    full_size: tuple[int, int] | None  # (w, h) of the file
    calib_size: tuple[int, int] | None  # (w, h) after resizing
    corners: np.ndarray | None
    detector: str | None  # "sb", "classic", or None when not found
    reason: str | None = None  # why no corners (None when found)


@dataclass
class ViewCorners:
    """One calibration pair: both sides, and whether it is usable."""

    view_id: str
    left: SideCorners
    right: SideCorners

    @property
    def ok(self) -> bool:
        return self.left.corners is not None and self.right.corners is not None

    @property
    def reason(self) -> str | None:
        if self.ok:
            return None
        parts = [f"{side}: {sc.reason}" for side, sc in (("left", self.left), ("right", self.right)) if sc.reason]
        return "; ".join(parts)


def board_points(board: BoardConfig) -> np.ndarray:
    """(N, 3) float32 board corners in mm, in the order OpenCV reports them (row by row)."""
    grid = np.mgrid[0 : board.cols, 0 : board.rows].T.reshape(-1, 2)
    pts = np.zeros((board.cols * board.rows, 3), np.float32)
    pts[:, :2] = grid * board.square_mm
    return pts


def resize_for_calib(gray: np.ndarray, scale: float) -> np.ndarray:
    """INTER_AREA resize by ``scale``; output size rounds to whole pixels."""
    if scale == 1.0:
        return gray
    h, w = gray.shape[:2]
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(gray, size, interpolation=cv2.INTER_AREA)


COARSE_WIDTH = 800  # images wider than this are searched coarse-to-fine


def _subpix(gray: np.ndarray, corners: np.ndarray, board: BoardConfig) -> np.ndarray:
    """cornerSubPix with a window of a third of the smallest square spacing (stays on its corner)."""
    grid = corners.reshape(board.rows, board.cols, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(), np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    win = int(np.clip(spacing / 3, 2, 25))
    pts = np.array(corners, dtype=np.float32).reshape(-1, 1, 2)  # a copy: cornerSubPix works in place
    return cv2.cornerSubPix(gray, pts, (win, win), (-1, -1), SUBPIX_CRITERIA).reshape(-1, 2)


def _find_direct(gray: np.ndarray, board: BoardConfig) -> tuple[np.ndarray | None, str | None]:
    pattern = (board.cols, board.rows)
    found, corners = cv2.findChessboardCornersSB(gray, pattern, SB_FLAGS)
    if found:
        return corners.reshape(-1, 2).astype(np.float32), "sb"
    found, corners = cv2.findChessboardCorners(gray, pattern, CLASSIC_FLAGS)
    if found:
        return _subpix(gray, corners, board), "classic"
    return None, None


def find_corners(gray: np.ndarray, board: BoardConfig) -> tuple[np.ndarray | None, str | None]:
    """(N, 2) float32 corners of an 8-bit grey image and the detector that found them.

    Small images are searched directly: ``findChessboardCornersSB``, else the classic detector
    + ``cornerSubPix``. Larger ones coarse-to-fine, because SB costs seconds on a 3 MP image:
    both detectors first run on a copy ``COARSE_WIDTH`` px wide, and the corners found there are
    refined at full size by ``cornerSubPix`` (window a third of the square spacing). Against the
    simulator's true corners at 2000x1500 this is at least as accurate as SB at full size
    (RMS 0.056 vs 0.063 px over 64 images) in a fifth of the time (docs/calibrate.md). A board too small to be found at the coarse size
    (squares under ~8 px there) is reported as not found.
    """
    h, w = gray.shape[:2]
    if w <= COARSE_WIDTH:
        return _find_direct(gray, board)
    c = COARSE_WIDTH / w
    coarse = cv2.resize(gray, (COARSE_WIDTH, max(1, round(h * c))), interpolation=cv2.INTER_AREA)
    corners, detector = _find_direct(coarse, board)
    if corners is None:
        return None, None
    c = coarse.shape[1] / w
    guess = (corners + 0.5) / c - 0.5  # INTER_AREA pixel-centre rule, back to this image's grid
    return _subpix(gray, guess, board).astype(np.float32), detector


def detect_side(path: str | os.PathLike, board: BoardConfig, scale: float) -> SideCorners:
    """Read, resize and search one image. An unreadable file is a rejection, not a crash."""
    path = str(path)
    try:
        img = read_image(path, gray=True)
    except DcdpError as exc:
        return SideCorners(path, None, None, None, None, reason=str(exc))
    if img.dtype != np.uint8:  # 16-bit PNG/TIFF, linear DNG: stretch to 8 bits for the detectors
        img = cv2.normalize(img.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    full = (img.shape[1], img.shape[0])
    small = resize_for_calib(img, scale)
    calib = (small.shape[1], small.shape[0])
    corners, detector = find_corners(small, board)
    if corners is None:
        return SideCorners(path, full, calib, None, None, reason=f"no {board.cols}x{board.rows} board found")
    return SideCorners(path, full, calib, corners, detector)


def _orient_like(reference: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Reverse ``corners`` if their order runs opposite to ``reference``'s.

    A board whose pattern is symmetric under a half turn can be reported from either end;
    stereo needs the same physical corner at the same index on both sides. The two cameras
    of a rig see the board nearly alike, so the first-to-last direction must agree.
    """
    if float(np.dot(reference[-1] - reference[0], corners[-1] - corners[0])) < 0:
        return corners[::-1].copy()
    return corners


def detect_views(
    view_ids: Sequence[str],
    left_paths: Sequence[str | os.PathLike],
    right_paths: Sequence[str | os.PathLike],
    board: BoardConfig,
    scale: float,
    *,
    workers: int = 0,
    progress: Callable[[str], None] | None = None,
) -> list[ViewCorners]:
    """Corners of every pair, in the given order; ``workers`` = 0 means one thread per core."""
    if not (len(view_ids) == len(left_paths) == len(right_paths)):
        raise ValueError("view_ids, left_paths and right_paths must have the same length")
    jobs = [p for pair in zip(left_paths, right_paths) for p in pair]
    n_workers = workers or os.cpu_count() or 1
    done = 0

    def one(path: str | os.PathLike) -> SideCorners:
        nonlocal done
        result = detect_side(path, board, scale)
        done += 1
        if progress and (done % 10 == 0 or done == len(jobs)):
            progress(f"corners: {done}/{len(jobs)} images")
        return result

    # cv2's own threads would fight the pool for the same cores
    previous = cv2.getNumThreads()
    cv2.setNumThreads(1 if n_workers > 1 else previous)
    try:
        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            sides = list(pool.map(one, jobs))
    finally:
        cv2.setNumThreads(previous)
    views = []
    for i, view_id in enumerate(view_ids):
        left, right = sides[2 * i], sides[2 * i + 1]
        if left.corners is not None and right.corners is not None:
            right.corners = _orient_like(left.corners, right.corners)
        views.append(ViewCorners(view_id, left, right))
    return views


def id_from_path(path: str | os.PathLike) -> str:
    """View id of a file: the digits of its stem (``left07.jpg`` -> ``07``), else the stem."""
    stem = Path(path).stem
    digits = "".join(ch for ch in stem if ch.isdigit())
    return digits or stem
