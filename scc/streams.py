"""Named, seeded random streams: one per physical source, shared by the batch engine and the SIL.

A stream's seed is derived from the run seed and its name only (numpy SeedSequence), and every
stream is consumed by a fixed number of values per slot whatever happens in the slot, so a
process that owns one stream (a vehicle, the link emulator, the evaluator) draws exactly the
numbers the batch engine draws for the same slot.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

CHUNK_SLOTS = 4096
"""Slots drawn at once for a bulk :meth:`Stream.take` (the batch engine's long runs)."""
SLOT_CHUNK_SLOTS = 64
"""Slots drawn at once when a process asks slot by slot (:meth:`Stream.next`, the SIL): a
4096-slot draw of 500 vehicles' streams took the link emulator 55 ms (200 ms under load) inside
slot 0, past its real-time report deadline, and held 4096 slots of numbers per vehicle."""


def stream_seed(run_seed: int, name: str) -> np.random.SeedSequence:
    return np.random.SeedSequence(entropy=int(run_seed), spawn_key=(zlib.crc32(name.encode()),))


@dataclass
class Stream:
    """`width` values per slot of one distribution ('normal', 'exponential' or 'uniform')."""

    run_seed: int
    name: str
    kind: str
    width: int
    _gen: np.random.Generator = field(init=False, repr=False)
    _buf: np.ndarray = field(init=False, repr=False)
    _pos: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        if self.kind not in ("normal", "exponential", "uniform"):
            raise ValueError(f"stream {self.name}: unknown kind {self.kind!r}")
        self._gen = np.random.Generator(np.random.PCG64(stream_seed(self.run_seed, self.name)))
        self._buf = np.empty((0, self.width))

    def _draw_into(self, out: np.ndarray) -> None:
        """Fill `out` (C-contiguous float64, shape (n, width)) with the generator's next values.

        The generator's sequence does not depend on how draws are batched, so drawing n slots
        here gives the same numbers as n single-slot draws.
        """
        if self.kind == "normal":
            self._gen.standard_normal(out=out)
        elif self.kind == "exponential":
            self._gen.standard_exponential(out=out)
        else:
            self._gen.random(out=out)

    def _draw(self, n: int) -> np.ndarray:
        out = np.empty((n, self.width))
        self._draw_into(out)
        return out

    def take(self, n_slots: int) -> np.ndarray:
        """The values of the next `n_slots` slots, shape (n_slots, width)."""
        out = np.empty((n_slots, self.width))
        done = 0
        while done < n_slots:
            if self._pos == len(self._buf):
                self._buf = self._draw(max(SLOT_CHUNK_SLOTS, min(CHUNK_SLOTS, n_slots - done)))
                self._pos = 0
            k = min(n_slots - done, len(self._buf) - self._pos)
            out[done:done + k] = self._buf[self._pos:self._pos + k]
            self._pos += k
            done += k
        return out

    def fill(self, out: np.ndarray) -> np.ndarray:
        """Write the values of the next len(out) slots into `out` and return it.

        `out` must be C-contiguous float64 of shape (n_slots, width). The same numbers as
        take(n_slots), without the intermediate copies: values still buffered from earlier
        take()/next() calls come first, the rest is drawn straight into `out`.
        """
        if out.shape[1:] != (self.width,) or not out.flags.c_contiguous:
            raise ValueError(f"stream {self.name}: fill needs a C-contiguous (n, {self.width}) array")
        n = out.shape[0]
        k = min(n, len(self._buf) - self._pos)
        if k:
            out[:k] = self._buf[self._pos:self._pos + k]
            self._pos += k
        if k < n:
            self._draw_into(out[k:])
        return out

    def next(self) -> np.ndarray:
        """The values of the next slot, shape (width,)."""
        return self.take(1)[0]


def process_noise(seed: int, uav: int) -> Stream:
    """w_j,t = L_w z (eq. 11): 6 standard normals per slot (uav is 1-based)."""
    return Stream(seed, f"process_noise/uav{uav}", "normal", 6)


def sensor_noise(seed: int, uav: int) -> Stream:
    """3 range errors (eq. 2), 2 velocity and 2 acceleration errors (eq. 8) per slot."""
    return Stream(seed, f"sensor_noise/uav{uav}", "normal", 7)


def fading(seed: int, beacon: int) -> Stream:
    """Rayleigh |h|^2 ~ Exp(1) of the UAV_B -> BS link, one per slot (beacon is 1-based)."""
    return Stream(seed, f"fading/beacon{beacon}", "exponential", 1)


def transmission(seed: int, uav: int) -> Stream:
    """One uniform per sensing link k = 0..2 of a UAV_A per slot: delivered iff u < P^(s)."""
    return Stream(seed, f"transmission/uav{uav}", "uniform", 3)


def ue_ranging(seed: int, ue: int, n_serving: int) -> Stream:
    """The UE's TWR range errors to its serving UAV_A (eq. 16), one per serving UAV_A per slot."""
    return Stream(seed, f"ue_ranging/ue{ue}", "normal", n_serving)


def command_jitter(seed: int, uav: int) -> Stream:
    """One uniform per delayed CC -> UAV_A datagram: the jitter of a timed latency event."""
    return Stream(seed, f"command_jitter/uav{uav}", "uniform", 1)


def command_loss(seed: int, uav: int) -> Stream:
    """One uniform per slot for a lossy CC -> UAV_A command link (SIL faults)."""
    return Stream(seed, f"command_loss/uav{uav}", "uniform", 1)


def limit_fading(seed: int, uav: int) -> Stream:
    """The causal limit's Monte-Carlo channel draws (:mod:`scc.schemes.limit`): |h|^2 ~ Exp(1)
    of UAV_A uav's three UAV_B links per sampled slot (not a run's fading)."""
    return Stream(seed, f"causal_limit/uav{uav}", "exponential", 3)
