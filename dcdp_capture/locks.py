"""One writer per session: an advisory lock on ``SESSION/.writer.lock`` that names its holder.

Two commands writing one session at once mix their results (two build-gt runs with different
settings fill one shard with both). Every stage that writes a session (simulate, capture,
calibrate, rectify, build-gt, stereo adapt, masks import, annotate's saves) holds this lock while
it writes; a second writer is refused with one sentence naming the holder (its PID, command and
since when), or, with ``wait_s``, waits that long first.

It is ``flock(2)``: the kernel releases it when its holder exits, however it exits (kill -9
included), so a stale lock file from a killed run is recognised by simply acquiring it. The
holder's description inside the file is advisory text for the message, rewritten by each holder.
Within one thread the lock is re-entrant (build-gt calls the adaptation stage, the demo calls
every stage in turn). Taking it also tidies what a killed writer left: a stage still marked
``running`` while nobody held the lock was interrupted, and is marked so; temporary files of the
stages' folders (not of out/train or out/eval, written by training runs without this lock) are removed.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

from .errors import SessionError
from .fsutil import now_iso, remove_stale_temporaries

LOCK_NAME = ".writer.lock"
_HELD: dict[tuple[Path, int], int] = {}  # (session root, thread) -> depth of nesting


def _describe(holder: dict) -> str:
    return f"`{holder.get('command', '?')}` (PID {holder.get('pid', '?')}, {holder.get('stage', '?')}, since {holder.get('since', '?')})"


def _read_holder(fd: int) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return json.loads(os.read(fd, 65536).decode() or "{}")
    except (OSError, ValueError):
        return {}


@contextlib.contextmanager
def session_writer(session, stage: str, *, wait_s: float = 0.0) -> Iterator[None]:
    """Hold ``session``'s writer lock for ``stage`` (see the module docstring). ``session`` is a
    :class:`~dcdp_capture.session.Session` (taken, not imported: the Session's own writers use this)."""
    root = Path(session.root).resolve()
    key = (root, threading.get_ident())  # re-entrant per thread; two threads take turns (annotate's server)
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield
        finally:
            _HELD[key] -= 1
        return
    path = root / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
            raise SessionError(f"{root} is not writable ({exc.strerror}); {stage} needs to write into the session.") from None
        raise
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    raise SessionError(
                        f"{root} is being written by {_describe(_read_holder(fd))}; wait for it to finish or stop it, "
                        f"then run {stage} again."
                    ) from None
                time.sleep(0.2)
        holder = {"pid": os.getpid(), "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]), "stage": stage, "since": now_iso()}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(holder).encode())
        _HELD[key] = 1
        try:
            _repair_stages(session)
            remove_stale_temporaries(_stage_folders(session))  # a killed writer's half-written files
            yield
        finally:
            del _HELD[key]
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _stage_folders(session) -> list[tuple[Path, bool]]:
    """Where the lock-holding stages write ((folder, recursive)): not out/train or out/eval, whose
    training runs write without this lock and may be running now."""
    root, out = session.root, session.out_dir
    deep = [root / d for d in ("calib", "scenes")] + [session.masks_dir, session.dropped_dir, session.truth_dir]
    deep += [session.pairs_dir, session.shards_dir, session.rectified_dir, session.report_dir, session.adapt_dir,
             session.masks_export_dir]
    return [(root, False), (out, False)] + [(d, True) for d in deep]


def _repair_stages(session) -> None:
    """Stages left ``running`` by a process that no longer holds the lock: ``interrupted``."""
    if not session.manifest_path.exists():
        return
    stale = [name for name, entry in session.manifest().data.get("stages", {}).items() if entry.get("status") == "running"]
    if stale:
        with session.update_manifest() as m:
            for name in stale:
                m.set_stage(name, "interrupted", **{k: v for k, v in m.stage(name).items() if k not in ("status", "time")})


def writes_session(stage: str, *, wait_s: float = 0.0):
    """Decorator: a stage function whose first argument is the Session holds its writer lock."""
    import functools

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(session, *args, **kwargs):
            with session_writer(session, stage, wait_s=wait_s):
                return fn(session, *args, **kwargs)

        return wrapper

    return decorate
