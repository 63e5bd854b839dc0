"""The CC's durable records and its checkpoint: what ``python -m cc --resume`` needs to continue
a live run from its last complete slot with no record lost.

At the end of every slot the CC writes its records and then replaces its checkpoint (a
temporary file renamed in place, :func:`write`): a crash of the CC (a kill, an exception) loses
nothing, the page cache outliving the process. Every ``SYNC_PERIOD_S`` of wall time (see
:mod:`cc.service`) and at the last slot it makes the records durable first (``fsync``) and
replaces the checkpoint durably (``fsync``, ``rename``, ``fsync`` the folder): a crash of the
machine loses at most the slots since then (the run is then started again, or resumed if the
files on disk agree with the checkpoint):

``slots.jsonl``        one JSON line per slot (the run's record; the checkpoint keeps its length)
``cc.rows``            the slot's trace row (``traces.npz`` at the end), fixed-size records
``cc.ue_errors``       every UE's realised error per slot, as the evaluator sends them
``cc.checkpoint``      the model state (x_bar and E of every UAV_A, eq. 13-14), the tally, the
                       counters, the clocks and the lengths of the three files above, in one
                       buffer (:func:`encode`: a JSON header, the arrays' raw bytes, a CRC-32)

A resumed CC truncates ``slots.jsonl`` and ``cc.rows`` to the lengths the checkpoint gives (a
slot written after the checkpoint is written again, identically: the other processes answer a
repeated slot with the same channel, the same reports and the same deliveries), restores the
state and goes on with the next slot. ``cc.ue_errors`` keeps every whole record, also those
after the checkpoint: each names its slot and a repeated slot has the same errors, and the
evaluator sends errors again only when a slot repeats, so errors that came between the
checkpoint and the end of the CC would otherwise be lost if the CC died before its next tick.
"""
from __future__ import annotations

import json
import os
import struct
import zlib
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scc import atomic

CHECKPOINT = "cc.checkpoint"
PREVIOUS = "cc.checkpoint.prev"
ROWS = "cc.rows"
UE_ERRORS = "cc.ue_errors"
FORMAT = 2
"""2: one buffer of :func:`encode` (1 was an ``.npz``: a zip archive per slot, most of the cost
of a slot's commit)."""
MAGIC = b"SCC-CKPT"
_HEAD = struct.Struct("<8sII")           # magic, header bytes, CRC-32 of everything after


class CheckpointError(ValueError):
    """The checkpoint cannot be used for this run; the message says why."""


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class RecordFile:
    """An append-only file of fixed-size float64 records (``width`` values each)."""

    def __init__(self, path: Path, width: int, keep: int | None = None, whole: bool = False) -> None:
        """Open `path` afresh, or (``keep`` = n) keep its first n records and append after;
        with ``whole``, keep every whole record there is (at least n)."""
        self.path, self.width = path, width
        if keep is None:
            self._f = open(path, "wb", buffering=0)
            self.count = 0
        else:
            size = path.stat().st_size if path.exists() else 0
            if size < keep * width * 8:
                raise CheckpointError(f"{path.name}: {size // (width * 8)} records, the checkpoint "
                                      f"says {keep}")
            if whole:
                keep = size // (width * 8)
            self._f = open(path, "r+b", buffering=0)
            self._f.truncate(keep * width * 8)
            self._f.seek(0, os.SEEK_END)
            self.count = keep

    def append(self, values: np.ndarray) -> None:
        v = np.ascontiguousarray(values, dtype="<f8").ravel()
        if v.size != self.width:
            raise ValueError(f"{self.path.name}: record of {v.size} values, expected {self.width}")
        self._f.write(v.tobytes())
        self.count += 1

    def read(self) -> np.ndarray:
        """Every record written so far, (count, width)."""
        data = np.fromfile(self.path, dtype="<f8", count=self.count * self.width)
        return data.reshape(self.count, self.width)

    def fileno(self) -> int:
        return self._f.fileno()

    def sync(self) -> None:
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


@dataclass(frozen=True)
class RowLayout:
    """How a trace row (``CcCore.trace_row``) maps to one flat record and back."""

    fields: tuple[tuple[str, tuple[int, ...], str], ...]     # (key, shape, dtype)

    @classmethod
    def of(cls, row: dict[str, np.ndarray]) -> "RowLayout":
        return cls(tuple((k, np.shape(v), np.asarray(v).dtype.str) for k, v in row.items()))

    @property
    def width(self) -> int:
        return sum(int(np.prod(shape)) for _, shape, _ in self.fields)

    def flatten(self, row: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([np.asarray(row[k], dtype=float).ravel() for k, _, _ in self.fields])

    def unflatten(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        out, i = {}, 0
        for k, shape, dtype in self.fields:
            n = int(np.prod(shape))
            out[k] = flat[i:i + n].reshape(shape).astype(dtype)
            i += n
        return out


def encode(arrays: dict[str, np.ndarray], meta: dict) -> bytes:
    """A checkpoint as one buffer: :data:`MAGIC`, the header's length and the CRC-32 of the rest,
    then a JSON header (``meta`` with the format, and each array's name, dtype and shape), then
    the arrays' bytes in that order (C order)."""
    blobs, index = [], []
    for name, value in arrays.items():
        a = np.ascontiguousarray(value)
        index.append([name, a.dtype.str, list(a.shape)])
        blobs.append(a.tobytes())
    header = json.dumps({"meta": {**meta, "format": FORMAT}, "arrays": index},
                        separators=(",", ":")).encode()
    body = header + b"".join(blobs)
    return _HEAD.pack(MAGIC, len(header), zlib.crc32(body)) + body


def decode(data: bytes) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the meta of :func:`encode`'s buffer; ValueError naming what is wrong (not
    a checkpoint, torn, a format of another version)."""
    if len(data) < _HEAD.size or data[:len(MAGIC)] != MAGIC:
        raise ValueError("no checkpoint header")
    _, n_header, crc = _HEAD.unpack_from(data)
    body = memoryview(data)[_HEAD.size:]
    if n_header > len(body) or zlib.crc32(body) != crc:
        raise ValueError("checksum mismatch (a torn or damaged file)")
    header = json.loads(bytes(body[:n_header]))
    arrays, i = {}, n_header
    for name, dtype, shape in header["arrays"]:
        dt = np.dtype(dtype)
        if dt.hasobject:
            raise ValueError(f"array {name}: dtype {dtype} holds objects")
        n = dt.itemsize * int(np.prod(shape, dtype=np.int64))
        if i + n > len(body):
            raise ValueError(f"array {name}: {n} bytes, {len(body) - i} left")
        arrays[name] = np.frombuffer(body[i:i + n], dtype=dt).reshape(shape).copy()
        i += n
    if i != len(body):
        raise ValueError(f"{len(body) - i} bytes after the last array")
    return arrays, header["meta"]


def write(path: Path, arrays: dict[str, np.ndarray], meta: dict, durable: bool = True) -> None:
    """Replace the checkpoint at `path` with `arrays` and the JSON `meta` (:func:`encode`).

    Durable: atomically (temporary file, fsync, rename over `path`, fsync of the folder).
    Else (every slot between durable ones) without fsync and without renaming over a file:
    on ext4 a rename over an existing file forces the new file's data to disk (``auto_da_alloc``,
    about 1-2 ms, most of a lockstep slot's CPU in the CC). The new file is written beside,
    `path` becomes :data:`PREVIOUS` and the new file `path`: a crash of the CC at any instant
    leaves `path` or, between the two renames, :data:`PREVIOUS` whole (:func:`find`)."""
    data = encode(arrays, meta)
    if durable:
        atomic.replace_file(path, lambda f: f.write(data))
        fsync_dir(path.parent)
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    try:
        left = memoryview(data)
        while left:
            left = left[os.write(fd, left):]
    finally:
        os.close(fd)
    previous = path.with_name(PREVIOUS)
    with suppress(FileNotFoundError):
        os.unlink(previous)
    with suppress(FileNotFoundError):
        os.rename(path, previous)               # the first write of a run has none
    os.rename(tmp, path)


def find(out: Path) -> Path | None:
    """The checkpoint in run folder `out`: :data:`CHECKPOINT`, or :data:`PREVIOUS` if the CC
    died between the two renames of :func:`write` (None: no checkpoint)."""
    for name in (CHECKPOINT, PREVIOUS):
        if (out / name).exists():
            return out / name
    return None


def read(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays and the meta of the checkpoint at `path`."""
    try:
        arrays, meta = decode(path.read_bytes())
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{path}: not a readable checkpoint ({err})") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {meta.get('format')!r}, expected {FORMAT}")
    return arrays, meta


def check_matches(meta: dict, expected: dict, path: Path) -> None:
    """Refuse a checkpoint of another run (scenario, scheme, seed, fleet size, mode)."""
    for key, want in expected.items():
        if meta.get(key) != want:
            raise CheckpointError(f"{path}: checkpoint of a run with {key} = {meta.get(key)!r}, "
                                  f"this run has {want!r}")
