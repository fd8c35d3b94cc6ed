"""Writing shards: samples appended one by one to a temporary file, renamed into place on close.

A shard is never seen half-written: until :meth:`ShardWriter.close` it lives under a temporary
name, and an exception (or Ctrl-C) removes it. Chunks are one sample deep and ``chunk_hw`` wide,
so a random crop touches few chunks; the shuffle filter goes with gzip for uint16 and floats.
The defaults were chosen by measurement (tools/bench_shards.py, docs/shards.md).

Integrity (schema 2): every chunk of the arrays carries HDF5's Fletcher-32 checksum, which HDF5 verifies on
every read (a damaged chunk cannot be read silently), and the ``sha256`` attribute holds, per
dataset, the SHA-256 of its samples' bytes in order, which ``verify_shard`` recomputes.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ..fsutil import atomic_path
from .schema import ARRAYS, KINDS, OPTIONAL, SCHEMA_VERSION, ShardError, check_kind, check_sample, required_attrs

DEFAULT_CHUNK_HW = (64, 64)
DEFAULT_COMPRESSION = ("gzip", 1)
FREE_MARGIN_BYTES = 64 << 20


class ShardWriter:
    """``with ShardWriter(path, kind, (H, W), attrs) as w: w.add(sample, pair_id, meta)``."""

    def __init__(
        self,
        path: str | Path,
        kind: str,
        size_hw: tuple[int, int],
        attrs: dict[str, Any],
        *,
        optional: tuple[str, ...] = (),
        chunk_hw: tuple[int, int] = DEFAULT_CHUNK_HW,
        compression: tuple[str, int | None] | None = DEFAULT_COMPRESSION,
        fletcher32: bool = True,  # off only to measure its cost (tools/bench_shards.py --integrity)
    ):
        check_kind(kind)
        for name in optional:
            if name not in OPTIONAL:
                raise ShardError(f"'{name}' is not an optional shard dataset (those are {', '.join(OPTIONAL)}).")
        full_attrs = {"schema_version": SCHEMA_VERSION, "kind": kind, **attrs}
        absent = [a for a in required_attrs(kind) if a not in full_attrs]
        if absent:
            raise ShardError(f"a '{kind}' shard needs the attributes {', '.join(absent)}.")
        self.path = Path(path)
        self.kind = kind
        self.size_hw = size_hw
        self.names = KINDS[kind] + tuple(optional)
        self.count = 0
        self._hashes = {name: hashlib.sha256() for name in (*self.names, "pair_id", "meta")}
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.path))
        self._file = self._stack.enter_context(h5py.File(tmp, "w"))
        for key, value in full_attrs.items():
            self._file.attrs[key] = json.dumps(value) if isinstance(value, dict) else value
        h, w = size_hw
        ch, cw = min(chunk_hw[0], h), min(chunk_hw[1], w)
        for name in self.names:
            spec = ARRAYS[name]
            tail = () if spec.channels is None else (spec.channels,)
            filters: dict[str, Any] = {}
            if compression is not None:
                filters = {"compression": compression[0], "compression_opts": compression[1]}
                filters["shuffle"] = spec.dtype.itemsize > 1  # byte shuffle helps multi-byte types only
            self._file.create_dataset(
                name, shape=(0, h, w, *tail), maxshape=(None, h, w, *tail), dtype=spec.dtype,
                chunks=(1, ch, cw, *tail), fletcher32=fletcher32, **filters,
            )
        text = h5py.string_dtype()
        self._file.create_dataset("pair_id", shape=(0,), maxshape=(None,), dtype=text, chunks=(64,))
        self._file.create_dataset("meta", shape=(0,), maxshape=(None,), dtype=text, chunks=(64,))

    def add(self, sample: dict[str, np.ndarray], pair_id: str, meta: dict[str, Any] | None = None) -> None:
        check_sample(sample, self.kind, self.size_hw)
        self._check_free_space(sum(a.nbytes for a in sample.values()))
        extra = set(sample) - set(self.names)
        if extra:
            raise ShardError(f"this shard was opened without {', '.join(sorted(extra))}; pass optional=... .")
        n = self.count
        for name in self.names:
            ds = self._file[name]
            ds.resize(n + 1, axis=0)
            ds[n] = sample[name]
            self._hashes[name].update(sample_bytes(sample[name]))
        for name, value in (("pair_id", pair_id), ("meta", json.dumps(meta or {}))):
            self._file[name].resize(n + 1, axis=0)
            self._file[name][n] = value
            self._hashes[name].update(text_bytes(value))
        self.count += 1

    def _check_free_space(self, sample_bytes: int) -> None:
        """HDF5 crashes (a segmentation fault) when the disk fills under it, so a sample is only added
        while the disk has room for it uncompressed plus FREE_MARGIN_BYTES (its chunk caches)."""
        free = shutil.disk_usage(self.path.parent).free
        if free < sample_bytes + FREE_MARGIN_BYTES:
            raise ShardError(f"{self.path}: the disk has {free / 1e6:.0f} MB free, writing the next sample needs about "
                             f"{(sample_bytes + FREE_MARGIN_BYTES) / 1e6:.0f} MB; free some space and run the command again.")

    def close(self) -> Path:
        """Finish the file and rename it into place."""
        self._file.attrs["num_samples"] = self.count
        self._file.attrs["sha256"] = json.dumps({name: h.hexdigest() for name, h in self._hashes.items()})
        self._stack.close()
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; nothing appears at ``path``."""
        self._stack.__exit__(ShardError, ShardError("aborted"), None)

    def __enter__(self) -> "ShardWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self._stack.__exit__(exc_type, exc, tb)


def sample_bytes(array: np.ndarray) -> bytes:
    """What the ``sha256`` attribute hashes for one sample of an array dataset: its bytes in C order."""
    return np.ascontiguousarray(array).tobytes()


def text_bytes(value: str | bytes) -> bytes:
    """... and for one entry of ``pair_id`` / ``meta``: its UTF-8 bytes."""
    return value if isinstance(value, bytes) else value.encode()
