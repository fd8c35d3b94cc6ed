"""Masks and review decisions: what the page saves, written so that two tabs can never corrupt it.

A mask save is optimistic: the page sends the working mask with the version (ETag, the SHA-256
of masks/NNNN.png, "none" when absent) it was loaded from. Under an exclusive lock on
``masks/.NNNN.lock`` (flock: it excludes threads and processes alike) the file is re-read; if its
version moved on, the save is refused (:class:`MaskConflict`) rather than silently overwriting the
other tab's strokes. Otherwise only the working blocks the page changed are written (so a mask
imported at full resolution keeps its detail wherever it was not touched) and the PNG is
replaced atomically: a reader sees the old file or the new one, never half of one.

Review decisions live in the manifest, ``pairs.scenes[NNNN].review`` =
``{"status": accepted|masked|rejected, "time", "excluded_pct", "mask_sha256", "tool"}``;
no ``review`` means unseen. build-gt leaves rejected pairs out of the shards (their files stay).
"""

from __future__ import annotations

import contextlib
import fcntl
from typing import Any, Iterator

import cv2
import numpy as np

from .. import __version__
from ..errors import DcdpError, ImageReadError, SessionError
from ..fsutil import now_iso, sha256_file
from ..imageio import read_image, write_image
from ..locks import writes_session
from ..session import Session
from .grid import WorkGrid

STATUSES = ("unseen", "accepted", "masked", "rejected")
NO_MASK = "none"


class MaskConflict(DcdpError):
    """The mask changed on disk since the page loaded it (another tab saved first)."""

    def __init__(self, pair_id: str, etag: str):
        super().__init__(f"mask {pair_id} was saved from another tab since this one loaded it; reload the pair.")
        self.etag = etag


def mask_etag(session: Session, pair_id: str) -> str:
    path = session.mask_path(pair_id)
    return sha256_file(path) if path.exists() else NO_MASK


@contextlib.contextmanager
def mask_lock(session: Session, pair_id: str) -> Iterator[None]:
    session.masks_dir.mkdir(parents=True, exist_ok=True)
    with open(session.masks_dir / f".{pair_id}.lock", "a") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def read_full_mask(session: Session, pair_id: str, size: tuple[int, int]) -> np.ndarray:
    """(H, W) bool exclude, from masks/NNNN.png (any size: resized nearest, as build-gt does)."""
    from ..gt.masks import drawn_pixels

    path = session.mask_path(pair_id)
    if not path.exists():
        return np.zeros((size[1], size[0]), bool)
    try:
        m = drawn_pixels(read_image(path)).astype(np.uint8)
    except ImageReadError as exc:
        raise SessionError(f"{session.rel(path)} cannot be read ({exc}); move it away to start that mask afresh.") from None
    if (m.shape[1], m.shape[0]) != size:
        m = cv2.resize(m, size, interpolation=cv2.INTER_NEAREST)
    return m > 0


def load_work_mask(session: Session, pair_id: str, grid: WorkGrid) -> tuple[np.ndarray, str]:
    """(h, w) bool working mask (a block is set if any of its pixels is) and its version."""
    with mask_lock(session, pair_id):
        etag = mask_etag(session, pair_id)
        full = read_full_mask(session, pair_id, (grid.full_w, grid.full_h))
    return grid.shrink_any(full), etag


@writes_session("annotate", wait_s=10.0)
def save_work_mask(session: Session, pair_id: str, grid: WorkGrid, work: np.ndarray, base_etag: str) -> dict[str, Any]:
    """Write the page's (h, w) working mask to masks/NNNN.png at full resolution; see module doc.

    Returns {"etag", "excluded_pct", "changed_blocks", "written"}; raises MaskConflict.
    """
    work = np.asarray(work, bool)
    with mask_lock(session, pair_id):
        etag = mask_etag(session, pair_id)
        if etag != base_etag:
            raise MaskConflict(pair_id, etag)
        old = read_full_mask(session, pair_id, (grid.full_w, grid.full_h))
        changed = work != grid.shrink_any(old)
        full = np.where(grid.expand(changed), grid.expand(work), old)
        n_changed = int(changed.sum())
        written = n_changed > 0
        if written:
            write_image(session.mask_path(pair_id), full.astype(np.uint8) * np.uint8(255))
            etag = mask_etag(session, pair_id)
    return {"etag": etag, "excluded_pct": round(100 * float(full.mean()), 3), "changed_blocks": n_changed, "written": written}


def review_of(entry: dict[str, Any] | None) -> dict[str, Any] | None:
    review = (entry or {}).get("review")
    return review if isinstance(review, dict) and review.get("status") in STATUSES[1:] else None


def status_of(entry: dict[str, Any] | None) -> str:
    review = review_of(entry)
    return review["status"] if review else "unseen"


@writes_session("annotate", wait_s=10.0)
def set_review(session: Session, pair_id: str, decision: str, *, excluded_pct: float | None = None) -> str:
    """Record ``decision`` (accept | reject | unseen | saved) for a pair; returns the new status.

    accept -> "masked" when the mask excludes anything, else "accepted"; reject -> "rejected";
    unseen -> the review is removed; saved (a mask save) -> "masked" unless the pair is rejected,
    and back to "accepted" when a saved mask of an accepted or masked pair is empty.
    """
    if decision not in ("accept", "reject", "unseen", "saved"):
        raise SessionError(f"'{decision}' is not a review decision (accept, reject, unseen).")
    if excluded_pct is None:
        path = session.mask_path(pair_id)
        excluded_pct = 100 * float(read_image(path).astype(bool).mean()) if path.exists() else 0.0
    with session.update_manifest() as m:
        entry = m.pairs("scenes").get(pair_id)
        if entry is None:
            raise SessionError(f"there is no scene pair {pair_id} in {session.root}'s manifest.")
        old = status_of(entry)
        if decision == "unseen":
            entry.pop("review", None)
            return "unseen"
        if decision == "reject":
            status = "rejected"
        elif decision == "accept":
            status = "masked" if excluded_pct > 0 else "accepted"
        elif old == "rejected":
            status = "rejected"
        elif excluded_pct > 0:
            status = "masked"
        elif old in ("accepted", "masked"):
            status = "accepted"
        else:
            return old  # an empty mask saved on an unseen pair decides nothing
        path = session.mask_path(pair_id)
        entry["review"] = {
            "status": status,
            "time": now_iso(),
            "excluded_pct": round(excluded_pct, 3),
            "mask_sha256": sha256_file(path) if path.exists() else None,
            "tool": f"dcdp annotate {__version__}",
        }
        return status


def pair_list(session: Session) -> list[dict[str, Any]]:
    """Every complete scene pair with its review status, whether it has a mask and a build."""
    entries = session.manifest().pairs("scenes")
    return [
        {
            "pair_id": pid,
            "status": status_of(entries.get(pid)),
            "has_mask": session.mask_path(pid).exists(),
            "built": (session.pairs_dir / f"{pid}.npz").exists(),
        }
        for pid in session.complete_pairs("scenes")
    ]


def counts(pairs: list[dict[str, Any]]) -> dict[str, int]:
    return {s: sum(p["status"] == s for p in pairs) for s in STATUSES}
