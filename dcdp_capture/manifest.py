"""``manifest.json``: the session's record of pairs, capture times, sync, flags, drops and stages.

Schema (version 1)::

    {
      "format": "dcdp-manifest", "version": 1,
      "session": NAME, "created": ISO-TIME, "dcdp_version": "0.1.0",
      "pairs": {
        "calib":  {"0001": PAIR, ...},
        "scenes": {"0001": PAIR, ...}
      },
      "dropped": [{"kind", "pair_id", "reason", "time", "files": {role: path under dropped/}}],
      "clock_offsets": [{"phone": "left"|"right", "offset_ms", "rtt_ms", "time"}],
      "stages": {STAGE: {"status": "done"|"failed"|"running", "time", ...stage details}}
    }

    PAIR = {"files": {"left": REL, "right": REL, "dp_left": REL, "dp_right": REL},
            "captured": {"left": ISO-TIME, "right": ISO-TIME},
            "sync_offset_ms": float | null, "source": "usb"|"adb"|"manual"|"sim"|...,
            "flags": {FLAG: DETAIL}, ...stage annotations}

Paths are relative to the session folder. Pair ids are 4-digit strings; a dropped id is never
given out again, so nothing captured can be overwritten by a re-take.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any, Iterator

from . import __version__
from .errors import SessionError
from .fsutil import atomic_write_json, now_iso

FORMAT = "dcdp-manifest"
VERSION = 1
KINDS = ("calib", "scenes")
STAGE_STATUSES = ("running", "done", "failed", "interrupted")  # interrupted: found running by the next writer (locks.py)


def format_pair_id(number: int) -> str:
    if not 0 < number <= 9999:
        raise ValueError(f"pair number {number} is outside 1..9999")
    return f"{number:04d}"


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"pair kind must be one of {KINDS}, got {kind!r}")


class Manifest:
    """An in-memory manifest. Load it with :meth:`load`, change it, :meth:`save` it.

    For changes that other processes may make at the same time, use
    :meth:`dcdp_capture.session.Session.update_manifest`, which locks, reloads and saves.
    """

    def __init__(self, data: dict[str, Any]):
        self.data = data

    # ------------------------------------------------------------------ files

    @classmethod
    def new(cls, session_name: str) -> "Manifest":
        return cls(
            {
                "format": FORMAT,
                "version": VERSION,
                "session": session_name,
                "created": now_iso(),
                "dcdp_version": __version__,
                "pairs": {kind: {} for kind in KINDS},
                "dropped": [],
                "clock_offsets": [],
                "stages": {},
            }
        )

    @classmethod
    def load(cls, path: str | Path) -> "Manifest":
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise SessionError(f"{path}: the session has no manifest.json (was it made with `dcdp session new`?).") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SessionError(f"{path}: manifest.json is not valid JSON ({exc}).") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise SessionError(f"{path}: not a dcdp manifest (no \"format\": \"{FORMAT}\").")
        version = data.get("version")
        if not isinstance(version, int) or version > VERSION:
            raise SessionError(
                f"{path}: manifest version {version!r} is newer than this dcdp understands ({VERSION}); upgrade dcdp."
            )
        for kind in KINDS:
            data.setdefault("pairs", {}).setdefault(kind, {})
        data.setdefault("dropped", [])
        data.setdefault("clock_offsets", [])
        data.setdefault("stages", {})
        return cls(data)

    def save(self, path: str | Path) -> None:
        atomic_write_json(path, self.data)

    def copy(self) -> "Manifest":
        return Manifest(copy.deepcopy(self.data))

    # ------------------------------------------------------------------ pairs

    def pairs(self, kind: str) -> dict[str, dict[str, Any]]:
        _check_kind(kind)
        return self.data["pairs"][kind]

    def pair(self, kind: str, pair_id: str) -> dict[str, Any]:
        try:
            return self.pairs(kind)[pair_id]
        except KeyError:
            raise SessionError(f"there is no {kind} pair {pair_id} in this session.") from None

    def used_ids(self, kind: str) -> set[str]:
        """Ids of pairs present or dropped: none of them may be given out again."""
        dropped = {d["pair_id"] for d in self.data["dropped"] if d["kind"] == kind}
        return set(self.pairs(kind)) | dropped

    def next_pair_id(self, kind: str, taken: set[str] | frozenset[str] = frozenset()) -> str:
        """The id after the highest ever used (in the manifest or in ``taken``, e.g. files on disk)."""
        used = self.used_ids(kind) | set(taken)
        highest = max((int(i) for i in used if i.isdigit()), default=0)
        return format_pair_id(highest + 1)

    def add_pair(
        self,
        kind: str,
        pair_id: str,
        files: dict[str, str],
        *,
        captured: dict[str, str] | None = None,
        sync_offset_ms: float | None = None,
        source: str = "unknown",
        **extra: Any,
    ) -> dict[str, Any]:
        if pair_id in self.used_ids(kind):
            raise SessionError(f"{kind} pair {pair_id} already exists in the manifest; ids are never reused.")
        entry = {
            "files": dict(files),
            "captured": dict(captured or {}),
            "sync_offset_ms": sync_offset_ms,
            "source": source,
            "flags": {},
            "added": now_iso(),
            **extra,
        }
        self.pairs(kind)[pair_id] = entry
        return entry

    def flag_pair(self, kind: str, pair_id: str, flag: str, detail: Any = True) -> None:
        self.pair(kind, pair_id).setdefault("flags", {})[flag] = detail

    def unflag_pair(self, kind: str, pair_id: str, flag: str) -> None:
        self.pair(kind, pair_id).setdefault("flags", {}).pop(flag, None)

    def flagged(self) -> Iterator[tuple[str, str, dict[str, Any]]]:
        """(kind, pair_id, flags) for every pair that carries a flag."""
        for kind in KINDS:
            for pair_id, entry in sorted(self.pairs(kind).items()):
                if entry.get("flags"):
                    yield kind, pair_id, entry["flags"]

    def record_drop(self, kind: str, pair_id: str, reason: str, moved: dict[str, str]) -> dict[str, Any]:
        """Move the pair's entry to ``dropped`` (the files were moved by the caller)."""
        entry = self.pairs(kind).pop(pair_id, None)
        record = {
            "kind": kind,
            "pair_id": pair_id,
            "reason": reason,
            "time": now_iso(),
            "files": moved,
            "entry": entry,
        }
        self.data["dropped"].append(record)
        return record

    # ------------------------------------------------------------------ clocks and stages

    def add_clock_offset(self, phone: str, offset_ms: float, rtt_ms: float, **extra: Any) -> None:
        self.data["clock_offsets"].append(
            {"phone": phone, "offset_ms": offset_ms, "rtt_ms": rtt_ms, "time": now_iso(), **extra}
        )

    def set_stage(self, stage: str, status: str, **info: Any) -> None:
        if status not in STAGE_STATUSES:
            raise ValueError(f"stage status must be one of {STAGE_STATUSES}, got {status!r}")
        self.data["stages"][stage] = {"status": status, "time": now_iso(), **info}

    def stage(self, stage: str) -> dict[str, Any] | None:
        return self.data["stages"].get(stage)

    def stage_done(self, stage: str) -> bool:
        entry = self.stage(stage)
        return bool(entry) and entry["status"] == "done"
