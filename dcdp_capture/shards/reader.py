"""Reading shards: lazy open, schema check, whole samples or windows; ``verify_shard``.

A damaged file never reads silently: HDF5 checks each chunk's Fletcher-32 checksum as it reads it
(schema 2), and any failure of the HDF5 library while opening or reading becomes a ShardError that
names the file (and the dataset and sample), so a training run stops with one sentence.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .schema import ARRAYS, KINDS, OPTIONAL, READABLE_VERSIONS, SCHEMA_VERSION, ShardError, required_attrs
from .writer import sample_bytes, text_bytes


class ShardReader:
    """One shard file. Opens on first use (so it can be handed to DataLoader workers unopened)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file: h5py.File | None = None
        if not self.path.is_file():
            raise ShardError(f"{self.path}: no such shard file.")

    @property
    def file(self) -> h5py.File:
        if self._file is None:
            try:
                self._file = h5py.File(self.path, "r")
            except OSError as exc:
                raise ShardError(f"{self.path}: not a readable HDF5 shard ({exc}).") from None
            try:
                self._check_schema()
            except (OSError, KeyError, RuntimeError, ValueError) as exc:  # HDF5 metadata damaged
                self.close()
                raise ShardError(f"{self.path}: damaged shard, its structure cannot be read ({_reason(exc)}); rebuild it.") from None
            except ShardError:
                self.close()
                raise
        return self._file

    def _check_schema(self) -> None:
        attrs = self._file.attrs
        version = attrs.get("schema_version")
        if version is None:
            raise ShardError(f"{self.path}: not a dcdp shard (no schema_version attribute).")
        if int(version) not in READABLE_VERSIONS:
            raise ShardError(
                f"{self.path}: written with shard schema {int(version)}; this dcdp reads schemas "
                f"{', '.join(map(str, READABLE_VERSIONS))} (writes {SCHEMA_VERSION})."
            )
        kind = self.kind
        if kind not in KINDS:
            raise ShardError(f"{self.path}: unknown shard kind '{kind}'.")
        for name in KINDS[kind] + ("pair_id", "meta"):
            if name not in self._file:
                raise ShardError(f"{self.path}: a '{kind}' shard must hold '{name}'.")

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "ShardReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:  # pickles unopened, for DataLoader workers
        return {"path": self.path, "_file": None, "_attrs": None}

    # ------------------------------------------------------------------ contents

    @property
    def kind(self) -> str:
        value = self.file.attrs["kind"]
        return value.decode() if isinstance(value, bytes) else str(value)

    @property
    def attrs(self) -> dict[str, Any]:
        """File attributes, decoded (JSON strings back to dicts); read once per open file."""
        if getattr(self, "_attrs", None) is None or self._file is None:
            self._attrs = self._read_attrs()
        return self._attrs

    def _read_attrs(self) -> dict[str, Any]:
        out = {}
        for key, value in self.file.attrs.items():
            if isinstance(value, bytes):
                value = value.decode()
            if isinstance(value, str) and value.startswith("{"):
                try:
                    value = json.loads(value)
                except json.JSONDecodeError:
                    pass
            out[key] = value.tolist() if isinstance(value, np.ndarray) else value
        return out

    @property
    def arrays(self) -> tuple[str, ...]:
        return tuple(n for n in ARRAYS if n in self.file)

    def __len__(self) -> int:
        return int(self.file["pair_id"].shape[0])

    @property
    def size_hw(self) -> tuple[int, int]:
        shape = self.file[KINDS[self.kind][0]].shape
        return int(shape[1]), int(shape[2])

    def pair_id(self, index: int) -> str:
        value = self.file["pair_id"][index]
        return value.decode() if isinstance(value, bytes) else str(value)

    def meta(self, index: int) -> dict[str, Any]:
        value = self.file["meta"][index]
        return json.loads(value.decode() if isinstance(value, bytes) else value)

    def read(self, index: int, names: tuple[str, ...] | None = None, window: tuple[int, int, int, int] | None = None) -> dict[str, np.ndarray]:
        """Arrays of sample ``index``; ``window`` = (y, x, h, w) reads only that crop."""
        if not 0 <= index < len(self):
            raise IndexError(f"sample {index} out of range for {self.path} ({len(self)} samples)")
        names = names or self.arrays
        sel: tuple[Any, ...] = (index,)
        if window is not None:
            y, x, h, w = window
            sel = (index, slice(y, y + h), slice(x, x + w))
        out = {}
        for name in names:
            try:
                out[name] = self.file[name][sel]
            except (OSError, RuntimeError, ValueError) as exc:  # a checksum or decompression failure
                raise ShardError(f"{self.path}: damaged shard, sample {index} of '{name}' cannot be read "
                                 f"({_reason(exc)}); rebuild it.") from None
        return out


def _reason(exc: BaseException) -> str:
    """HDF5's message, first line only (its own stack is long)."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:160]


def checksum_problems(path: str | Path) -> list[str]:
    """Every dataset read in full and compared with its recorded SHA-256 (schema 2; a schema 1
    shard has none to compare: an empty list). A damaged chunk fails HDF5's own checksum first."""
    try:
        with ShardReader(path) as reader:
            recorded = reader.attrs.get("sha256")
            if recorded is None:
                return []
            problems = []
            for name, expected in recorded.items():
                if name not in reader.file:
                    problems.append(f"{name}: recorded in the checksums but missing")
                    continue
                h, ds = hashlib.sha256(), reader.file[name]
                try:
                    for i in range(ds.shape[0]):
                        h.update(text_bytes(ds[i]) if ds.dtype.kind == "O" else sample_bytes(ds[i]))
                except (OSError, RuntimeError, ValueError) as exc:
                    problems.append(f"{name}: damaged, sample {i} cannot be read ({_reason(exc)})")
                    continue
                if h.hexdigest() != expected:
                    problems.append(f"{name}: checksum mismatch (the data changed after it was written)")
            return problems
    except ShardError as exc:
        return [str(exc)]


def verify_shard(path: str | Path) -> list[str]:
    """Problems found in a shard (empty list: it is sound): readability and checksums, schema,
    shapes, NaNs, empty masks."""
    problems = checksum_problems(path)
    if problems:
        return problems
    try:
        reader = ShardReader(path)
        kind = reader.kind
    except ShardError as exc:
        return [str(exc)]
    with reader:
        try:
            problems += _content_problems(reader, kind)
        except (ShardError, OSError, RuntimeError, ValueError) as exc:  # a schema 1 shard has no checksums to warn first
            problems.append(str(exc) if isinstance(exc, ShardError) else f"{reader.path}: damaged ({_reason(exc)})")
    return problems


def _content_problems(reader: ShardReader, kind: str) -> list[str]:
    problems: list[str] = []
    attrs = reader.attrs
    missing = [a for a in required_attrs(kind) if a not in attrs]
    if missing:
        problems.append(f"missing attributes: {', '.join(missing)}")
    n, (h, w) = len(reader), reader.size_hw
    for name in KINDS[kind] + tuple(o for o in OPTIONAL if o in reader.file):
        ds, spec = reader.file[name], ARRAYS[name]
        expect = (n, h, w) if spec.channels is None else (n, h, w, spec.channels)
        if ds.shape != expect:
            problems.append(f"{name}: shape {ds.shape}, expected {expect}")
        if ds.dtype != spec.dtype:
            problems.append(f"{name}: dtype {ds.dtype}, expected {spec.dtype}")
    for i in range(n):
        sample = reader.read(i, names=tuple(x for x in ("inv_depth", "disparity", "confidence", "mask") if x in reader.file))
        for name in ("inv_depth", "disparity", "confidence"):
            if name in sample and not np.isfinite(sample[name]).all():
                problems.append(f"sample {i} ({reader.pair_id(i)}): {name} has NaN or inf values")
        mask = sample["mask"]
        if not mask.any():
            problems.append(f"sample {i} ({reader.pair_id(i)}): the mask is empty (no valid ground truth)")
        elif (sample["inv_depth"][mask > 0] <= 0).any():
            problems.append(f"sample {i} ({reader.pair_id(i)}): inv_depth <= 0 inside the mask")
    return problems
