"""Field values on the wire: float32 rounding and the checks that give a clear error.

Every real number on the wire is a MAVLink ``float`` (IEEE float32, including the COMMAND_LONG
params), rounded once when packed; :func:`to_float32` is the same rounding and the batch
engine rounds identically, so SIL and batch see the same numbers. Integers carried in a float32
param (slot_ms, custom modes) are exact only up to 2^24.
"""
from __future__ import annotations

import math
import struct
from typing import Sequence

import numpy as np

from .ids import UINT32_MAX

_F32 = struct.Struct("<f")


def to_float32(value: float) -> float:
    """``value`` rounded to float32 (round to nearest even, as pymavlink's struct packing and
    numpy's ``float32`` round), as it will read after a MAVLink round trip.

    Magnitudes beyond float32's range become +-inf (struct packing would raise instead).
    """
    try:
        return _F32.unpack(_F32.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)


def check_int_range(name: str, value: int, low: int, high: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an int in ``[low, high]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not low <= int(value) <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value}")


def check_slot_ms(slot_ms: int) -> int:
    """A slot stamp valid for a uint32 time_boot_ms field, as an int."""
    check_int_range("slot_ms", slot_ms, 0, UINT32_MAX)
    return int(slot_ms)


def pair(name: str, values: Sequence[float]) -> tuple[float, float]:
    """A 2-vector (x, y) rounded to float32; ``ValueError`` unless it has two components."""
    if len(values) != 2:
        raise ValueError(f"{name} must have 2 components (x, y), got {len(values)}")
    return to_float32(values[0]), to_float32(values[1])


def param_to_int(value: float) -> int | None:
    """A COMMAND_LONG float param as a non-negative integer, or None if it is not one."""
    if not math.isfinite(value) or value < 0 or value != math.floor(value):
        return None
    return int(value)
