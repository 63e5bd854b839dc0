"""Sensing-scheduling schemes: one module each, registered by name.

A scheme module defines

* ``NAME``        its name (``--scheme NAME``, ``scheme.name``);
* ``CONTROLLED``  False for the conventional system of Sec. V-A (no command, B u removed);
* ``OPTIONS``     its own parameters with their defaults (``scheme.options`` in a scenario);
* ``table(sc, world, values)``  optional: constants it derives from the world before a run
  (a 2-D float array, ``sp.table``);
* ``LOOKAHEAD``   optional (default 0): how many slots of open-loop look-ahead it needs of the
  state; ``pl.ahead`` then has 1 + LOOKAHEAD columns for it (see scc.scheduling.look_ahead);
* ``plan(t, sp, cc, st, pl)``  numba-compiled: for slot t, schedule (``pl.phi``) and allocate
  (``pl.theta``, ``pl.ps``, ``pl.cap_hit``, ``pl.p_cl``) every UAV_A. It is called by
  :func:`scc.slot.cc_plan` after the predicted moments (``pl.qc``, ``pl.qo``, eq. 29-30),
  ``pl.kappa`` (eq. 50) and the slot's SNRs (``pl.gamma``, eq. 69) are set; it may read the
  CC's state ``st`` (:class:`~scc.records.CcState`), the constants ``cc``
  (:class:`~scc.records.CcModel`) and its parameters ``sp`` (:class:`~scc.records.SchemeParams`).

Adding a scheme is one new module here and its name in ``REGISTERED``; the CLI, the config
validation, the batch engine and the CC pick it up from there.
"""
from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..records import SchemeParams

REGISTERED = ("proposed", "continuous", "periodic", "none", "optimized")

SCHEMES: tuple[ModuleType, ...] = tuple(importlib.import_module(f"{__name__}.{name}")
                                        for name in REGISTERED)


def names() -> tuple[str, ...]:
    return REGISTERED


def get(name: str) -> ModuleType:
    """The scheme module registered as `name`."""
    try:
        return SCHEMES[REGISTERED.index(name)]
    except ValueError:
        raise ValueError(f"unknown scheme {name!r}; registered: {', '.join(REGISTERED)}") from None


def code(name: str) -> int:
    """The scheme's index in the registry (what the compiled dispatch branches on)."""
    get(name)
    return REGISTERED.index(name)


def parameters(sc, world) -> "SchemeParams":
    """The :class:`~scc.records.SchemeParams` of scenario `sc`'s scheme (``sc.scheme``) in
    `world` (built from the same scenario)."""
    import numpy as np

    from ..blocklength import per_link_target, q_inverse
    from ..records import SchemeParams
    s = sc.scheme
    module = get(s.name)
    values = np.array([float(s.options.get(k, v)) for k, v in module.OPTIONS.items()], dtype=float)
    table = module.table(sc, world, values) if hasattr(module, "table") else np.zeros((0, 0))
    return SchemeParams(code(s.name), float(s.scaling_factor) ** 2, int(s.periodic_interval_slots),
                        float(s.success_rate), q_inverse(1.0 - per_link_target(s.success_rate)),
                        lookahead(s.name), values, np.ascontiguousarray(table, dtype=float))


def lookahead(name: str) -> int:
    """Slots of open-loop look-ahead scheme `name` needs (its LOOKAHEAD, default 0)."""
    return int(getattr(get(name), "LOOKAHEAD", 0))
