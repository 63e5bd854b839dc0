"""Named random streams: the numbers of a slot do not depend on how they were asked for."""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from scc import streams


def reference(seed: int, name: str, draw: str, n: int, width: int) -> np.ndarray:
    """The stream's first n slots, drawn by hand from its documented seed derivation."""
    ss = np.random.SeedSequence(entropy=seed, spawn_key=(zlib.crc32(name.encode()),))
    gen = np.random.Generator(np.random.PCG64(ss))
    return getattr(gen, draw)((n, width))


@pytest.mark.parametrize("make,draw,width", [
    (streams.transmission, "random", 3),
    (streams.sensor_noise, "standard_normal", 7),
    (streams.fading, "standard_exponential", 1),
])
def test_slot_by_slot_bulk_and_mixed_draws_give_the_same_numbers(make, draw, width):
    n = streams.CHUNK_SLOTS + 3 * streams.SLOT_CHUNK_SLOTS + 5
    want = reference(11, make(11, 4).name, draw, n, width)
    s = make(11, 4)
    one_by_one = np.array([s.next() for _ in range(n)])
    assert np.array_equal(one_by_one, want)
    s = make(11, 4)
    mixed = [s.next(), s.take(streams.SLOT_CHUNK_SLOTS), s.next(), s.take(streams.CHUNK_SLOTS),
             s.fill(np.empty((7, width))), s.next()]
    mixed = np.vstack([np.atleast_2d(m) for m in mixed])
    assert np.array_equal(mixed, want[:len(mixed)])
    assert np.array_equal(make(11, 4).take(n), want)


def test_slot_by_slot_draws_hold_a_small_buffer():
    s = streams.sensor_noise(3, 1)
    s.next()
    assert s._buf.shape == (streams.SLOT_CHUNK_SLOTS, 7)   # not CHUNK_SLOTS of 7 numbers
    s.take(10_000)
    assert s._buf.shape[0] <= streams.CHUNK_SLOTS
