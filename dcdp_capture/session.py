"""The session folder (docs/design.md, "Session folder"): layout, creation, inventory, drops.

``SESSION`` on the command line is a path, or a name under the sessions root
(``$DCDP_SESSIONS``, else ``./calib_sessions``). A :class:`Session` knows where every file of the
contract lives; stages ask it for paths rather than building them.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from .config import SessionConfig, dump_toml, load_config, load_layers
from .errors import SessionError
from .fsutil import atomic_write_text, outputs
from .locks import writes_session
from .manifest import KINDS, Manifest

SESSIONS_ENV = "DCDP_SESSIONS"
DEFAULT_SESSIONS_ROOT = "calib_sessions"
IMAGE_EXTS = ("png", "jpg", "tif", "dng")
SIDES = ("left", "right")
_PAIR_FILE = re.compile(r"^(\d{4})\.(png|jpg|jpeg|tif|tiff|dng)$", re.IGNORECASE)
_DP_FILE = re.compile(r"^(\d{4})_(left|right)\.png$")
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def sessions_root() -> Path:
    return Path(os.environ.get(SESSIONS_ENV) or DEFAULT_SESSIONS_ROOT)


def resolve_session_path(arg: str | os.PathLike) -> Path:
    """A path as given, or a bare name under the sessions root."""
    text = os.fspath(arg)
    path = Path(text)
    if path.is_absolute() or os.sep in text or text.startswith(".") or path.exists():
        return path
    return sessions_root() / text


DEFAULT_CONFIGS = Path(__file__).resolve().parent / "defaults"  # rig.toml, board.toml (package data)
CONFIG_FILES = ("rig.toml", "board.toml")


def config_layers(extra: Path | None = None) -> list[Path]:
    """Where a new session's config comes from, lowest priority first: each of rig.toml and
    board.toml from the sessions root, or the package's own copy where the root has none (so dcdp
    starts from any folder; `dcdp init` writes editable copies), then ``extra``."""
    root = sessions_root()
    layers = [root / name if (root / name).is_file() else DEFAULT_CONFIGS / name for name in CONFIG_FILES]
    return layers + ([extra] if extra else [])


def init_sessions_root(root: Path) -> list[Path]:
    """Write editable copies of the default rig.toml and board.toml into ``root`` (created); a file
    already there is kept, never overwritten. Returns the files written."""
    root.mkdir(parents=True, exist_ok=True)
    written = []
    for name in CONFIG_FILES:
        target = root / name
        if not target.exists():
            atomic_write_text(target, (DEFAULT_CONFIGS / name).read_text())
            written.append(target)
    return written


@dataclass
class Inventory:
    """What is on disk, per folder, and what is missing."""

    counts: dict[str, int] = field(default_factory=dict)
    missing_sides: dict[str, list[str]] = field(default_factory=dict)  # "calib/right" -> ids
    missing_dp: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {"counts": self.counts, "missing_sides": self.missing_sides, "missing_dp": self.missing_dp}


class Session:
    """One session folder. Open an existing one with :meth:`open`, make one with :meth:`create`."""

    def __init__(self, root: Path):
        self.root = Path(root)

    # ------------------------------------------------------------------ opening

    @classmethod
    def open(cls, arg: str | os.PathLike) -> "Session":
        root = resolve_session_path(arg)
        if not root.is_dir():
            raise SessionError(f"no session folder at {root}; create one with `dcdp session new NAME`.")
        if not (root / "session.toml").is_file():
            raise SessionError(f"{root} is not a dcdp session (it has no session.toml).")
        return cls(root)

    @classmethod
    def create(cls, arg: str | os.PathLike, config: SessionConfig | None = None, *, config_file: Path | None = None) -> "Session":
        """Make the folder layout, ``session.toml`` and an empty manifest.

        Without ``config``, it is merged from the sessions root's rig.toml and board.toml and
        ``config_file``. An existing non-empty folder is refused: nothing is ever overwritten.
        """
        root = resolve_session_path(arg)
        if not _NAME.match(root.name):
            raise SessionError(f"'{root.name}' is not a usable session name (letters, digits, '.', '_', '-').")
        if root.exists() and any(root.iterdir()):
            raise SessionError(f"{root} already exists and is not empty; choose another name.")
        if config is None:
            config = load_layers(config_layers(config_file))
        session = cls(root)
        for sub in session.layout_dirs():
            sub.mkdir(parents=True, exist_ok=True)
        atomic_write_text(root / "session.toml", dump_toml(config, header=f"dcdp session '{root.name}'"))
        Manifest.new(root.name).save(session.manifest_path)
        return session

    def layout_dirs(self) -> list[Path]:
        dirs = [self.image_dir(kind, side) for kind in KINDS for side in SIDES]
        return dirs + [self.dp_dir, self.masks_dir, self.dropped_dir, self.out_dir]

    # ------------------------------------------------------------------ paths

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def config_path(self) -> Path:
        return self.root / "session.toml"

    @functools.cached_property
    def config(self) -> SessionConfig:
        return load_config(self.config_path)

    def with_config(self, config: SessionConfig) -> "Session":
        """The same folder seen with other settings, in memory only (session.toml is not touched):
        what probes and benchmarks use to try a setting on a session."""
        other = Session(self.root)
        other.config = config  # fills the cached property
        return other

    @property
    def manifest_path(self) -> Path:
        return self.root / "manifest.json"

    def image_dir(self, kind: str, side: str) -> Path:
        if kind not in KINDS or side not in SIDES:
            raise ValueError(f"bad image folder {kind}/{side}")
        return self.root / kind / side

    def image_path(self, kind: str, side: str, pair_id: str, ext: str = "png") -> Path:
        return self.image_dir(kind, side) / f"{pair_id}.{ext}"

    def find_image(self, kind: str, side: str, pair_id: str) -> Path | None:
        """The file of one side of a pair, whatever its extension, or None."""
        for path in sorted(self.image_dir(kind, side).glob(f"{pair_id}.*")):
            if _PAIR_FILE.match(path.name):
                return path
        return None

    @property
    def dp_dir(self) -> Path:
        return self.root / "scenes" / "dp"

    def dp_path(self, pair_id: str, side: str) -> Path:
        if side not in SIDES:
            raise ValueError(f"bad DP side {side!r}")
        return self.dp_dir / f"{pair_id}_{side}.png"

    @property
    def masks_dir(self) -> Path:
        return self.root / "masks"

    def mask_path(self, pair_id: str) -> Path:
        return self.masks_dir / f"{pair_id}.png"

    @property
    def dropped_dir(self) -> Path:
        return self.root / "dropped"

    @property
    def truth_dir(self) -> Path:
        return self.root / "truth"

    @property
    def out_dir(self) -> Path:
        return self.root / "out"

    # what the stages write under out/ (docs/design.md, "Session folder"); one name each, here
    @property
    def calibration_path(self) -> Path:
        return self.out_dir / "calibration.json"

    @property
    def maps_path(self) -> Path:
        """The rectification maps at full resolution (calib/rectify.py's npz)."""
        return self.out_dir / "maps_full.npz"

    @property
    def corners_path(self) -> Path:
        return self.out_dir / "corners.npz"

    @property
    def rectified_dir(self) -> Path:
        return self.out_dir / "rectified"

    @property
    def pairs_dir(self) -> Path:
        """build-gt's per-pair results (NNNN.npz), from which the shards are written."""
        return self.out_dir / "pairs"

    @property
    def shards_dir(self) -> Path:
        return self.out_dir / "shards"

    @property
    def report_dir(self) -> Path:
        return self.out_dir / "report"

    @property
    def masks_export_dir(self) -> Path:
        return self.out_dir / "masks_export"

    @property
    def adapt_dir(self) -> Path:
        """Stereo weights adapted to this session (gt/adapt.py), one folder per key."""
        return self.out_dir / "adapt"

    def rel(self, path: Path) -> str:
        return Path(path).relative_to(self.root).as_posix()

    # ------------------------------------------------------------------ manifest

    def manifest(self) -> Manifest:
        return Manifest.load(self.manifest_path)

    @contextlib.contextmanager
    def update_manifest(self) -> Iterator[Manifest]:
        """Lock, reload, yield the manifest for changes, save atomically, unlock.

        The lock (flock on ``.manifest.lock``) makes concurrent writers (capture workers,
        build workers, two annotation tabs) take turns, so no update is lost.
        """
        lock_path = self.root / ".manifest.lock"
        with open(lock_path, "a") as lock:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
            try:
                manifest = self.manifest()
                yield manifest
                manifest.save(self.manifest_path)
            finally:
                fcntl.flock(lock.fileno(), fcntl.LOCK_UN)

    # ------------------------------------------------------------------ inventory

    def pair_ids_on_disk(self, kind: str, side: str) -> set[str]:
        folder = self.image_dir(kind, side)
        if not folder.is_dir():
            return set()
        return {m.group(1) for p in folder.iterdir() if (m := _PAIR_FILE.match(p.name))}

    def dp_ids_on_disk(self) -> dict[str, set[str]]:
        found: dict[str, set[str]] = {side: set() for side in SIDES}
        if self.dp_dir.is_dir():
            for p in self.dp_dir.iterdir():
                if m := _DP_FILE.match(p.name):
                    found[m.group(2)].add(m.group(1))
        return found

    def complete_pairs(self, kind: str) -> list[str]:
        """Ids with both sides on disk, sorted. Pairs with one side are reported by inventory()."""
        return sorted(self.pair_ids_on_disk(kind, "left") & self.pair_ids_on_disk(kind, "right"))

    def inventory(self) -> Inventory:
        inv = Inventory()
        for kind in KINDS:
            ids = {side: self.pair_ids_on_disk(kind, side) for side in SIDES}
            for side in SIDES:
                inv.counts[f"{kind}/{side}"] = len(ids[side])
            for side, other in (("left", "right"), ("right", "left")):
                missing = sorted(ids[other] - ids[side])
                if missing:
                    inv.missing_sides[f"{kind}/{side}"] = missing
        dp = self.dp_ids_on_disk()
        inv.counts["scenes/dp"] = len(dp["left"] & dp["right"])
        scene_ids = self.pair_ids_on_disk("scenes", "left")
        inv.missing_dp = sorted(scene_ids - (dp["left"] & dp["right"]))
        inv.counts["masks"] = len(outputs(self.masks_dir, "*.png"))
        inv.counts["dropped"] = len(self.manifest().data["dropped"])
        return inv

    # ------------------------------------------------------------------ dropping

    def pair_files(self, kind: str, pair_id: str) -> dict[str, Path]:
        """Every file on disk that belongs to a pair, by role."""
        files: dict[str, Path] = {}
        for side in SIDES:
            if (p := self.find_image(kind, side, pair_id)) is not None:
                files[side] = p
        if kind == "scenes":
            for side in SIDES:
                if (p := self.dp_path(pair_id, side)).exists():
                    files[f"dp_{side}"] = p
            if (p := self.mask_path(pair_id)).exists():
                files["mask"] = p
        return files

    @writes_session("session drop")
    def drop_pair(self, kind: str, pair_id: str, reason: str) -> dict[str, Any]:
        """Move a pair's files into ``dropped/KIND/`` and record it; nothing is deleted.

        The id is never given out again, so a re-take gets a new number.
        """
        files = self.pair_files(kind, pair_id)
        with self.update_manifest() as manifest:
            if pair_id not in manifest.pairs(kind) and not files:
                raise SessionError(f"there is no {kind} pair {pair_id} in {self.root}.")
            target_dir = self.dropped_dir / kind
            target_dir.mkdir(parents=True, exist_ok=True)
            moved = {}
            for role, src in files.items():
                dst = _free_name(target_dir / f"{pair_id}_{role}{src.suffix}")
                shutil.move(src, dst)
                moved[role] = self.rel(dst)
            return manifest.record_drop(kind, pair_id, reason, moved)


def _free_name(path: Path) -> Path:
    """``path``, or ``path`` with ``.1``, ``.2`` ... before the suffix if it is taken."""
    candidate, n = path, 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}.{n}{path.suffix}")
    return candidate
