"""The autopilot flavours the SIL's vehicles fly and its CC drives: a registry by name and by
the HEARTBEAT ``autopilot`` field. What a flavour is: :mod:`scc.flavours.base`; each flavour's
behaviour: :mod:`scc.flavours.ardupilot`, :mod:`scc.flavours.px4`."""
from __future__ import annotations

from .ardupilot import ARDUPILOT
from .base import Flavour
from .px4 import PX4

_ALL: tuple[Flavour, ...] = (ARDUPILOT, PX4)
_BY_NAME = {f.name: f for f in _ALL}
_BY_AUTOPILOT = {f.autopilot: f for f in _ALL}


def names() -> tuple[str, ...]:
    """The flavours' names, as ``sil.autopilot`` and ``--autopilot`` spell them."""
    return tuple(_BY_NAME)


def flavour(name: str) -> Flavour:
    """The flavour called ``name``; ValueError naming the choices for any other name."""
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown autopilot flavour {name!r}; choose one of {list(names())}") from None


def of_autopilot(autopilot: int | None) -> Flavour | None:
    """The flavour a HEARTBEAT's ``autopilot`` field (MAV_AUTOPILOT) announces, None if neither."""
    return _BY_AUTOPILOT.get(autopilot)
