"""Atomic writes, hashes and provenance: every file the pipeline writes goes through here.

A file is written to a temporary name in its own folder and renamed into place, so a reader
(or an interrupted run) never sees half a file. Provenance records how an output was made.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any, Iterator

from . import __version__


def _current_umask() -> int:
    mask = os.umask(0)  # the only portable way to read it; restored at once
    os.umask(mask)
    return mask


# mkstemp creates files 0600; outputs should get the permissions a plain open() would give them
_FILE_MODE = 0o666 & ~_current_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    The temporary name keeps the suffix, so writers that dispatch on it (cv2, h5py) work.
    On an exception the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        with open(tmp_path, "rb") as fh:  # data on disk before the rename makes it visible
            os.fsync(fh.fileno())
        os.chmod(tmp_path, _FILE_MODE)
        os.replace(tmp_path, path)
    except OSError as exc:
        if exc.filename is None and exc.errno is not None:  # a writer given a file object: name the output
            raise OSError(exc.errno, exc.strerror, str(path)) from exc
        raise
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    # numpy scalars and arrays, Paths: the types our outputs actually contain
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def sha256_file(path: str | os.PathLike, chunk_bytes: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk_bytes), b""):
            h.update(block)
    return h.hexdigest()


def now_iso() -> str:
    """Local time with its UTC offset, to the millisecond."""
    return _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")


def provenance(inputs: dict[str, str | os.PathLike] | None = None, **extra: Any) -> dict[str, Any]:
    """What made an output: command line, dcdp version, time, host, input hashes.

    ``inputs`` maps a role ("calibration", "session.toml") to a file whose SHA-256 is recorded.
    """
    record: dict[str, Any] = {
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "dcdp_version": __version__,
        "time": now_iso(),
        "python": platform.python_version(),
        "host": platform.node(),
    }
    if inputs:
        record["inputs_sha256"] = {role: sha256_file(p) for role, p in inputs.items()}
    record.update(extra)
    return record


def outputs(folder: str | os.PathLike, pattern: str) -> list[Path]:
    """Files in ``folder`` matching ``pattern``, sorted, without hidden ones: a killed run's temporary
    files (``.NAME.XXXX.tmp.EXT``, atomic_path) match ``*.EXT`` in pathlib's glob, and are not outputs."""
    folder = Path(folder)
    return sorted(p for p in folder.glob(pattern) if not p.name.startswith(".")) if folder.is_dir() else []


def remove_stale_temporaries(folders: list[tuple[Path, bool]]) -> list[Path]:
    """Delete the temporary files atomic_path leaves when its process is killed (``.*.tmp*``) in
    ``folders`` ((folder, recursive) pairs); the caller makes sure no live writer uses them."""
    removed = []
    for folder, recursive in folders:
        if not folder.is_dir():
            continue
        for p in folder.rglob(".*.tmp*") if recursive else folder.glob(".*.tmp*"):
            if p.is_file():
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
    return removed
