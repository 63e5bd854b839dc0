"""Sensing-scheduling schemes: one module each, registered by name in :mod:`scc.scheme_registry`.

The registry (:class:`~scc.scheme_registry.SchemeSpec`) holds what the configuration and the
CLI need without compiling anything: the scheme's name, whether it controls (False for the
conventional system of Sec. V-A: no command, B u removed), its own options with their defaults
(``scheme.options`` in a scenario) and how many slots of open-loop look-ahead of the state it
needs (``pl.ahead`` then has 1 + lookahead columns, see :func:`scc.models.scheduling.look_ahead`).

The scheme's module ``scc.schemes.<name>`` defines

* ``plan(t, sp, cc, st, pl)``  numba-compiled: for slot t, schedule (``pl.phi``) and allocate
  (``pl.theta``, ``pl.ps``, ``pl.cap_hit``, ``pl.p_cl``) every UAV_A. It is called by
  :func:`scc.slot.cc_plan` after the predicted moments (``pl.qc``, ``pl.qo``, eq. 29-30),
  ``pl.kappa`` (eq. 50) and the slot's SNRs (``pl.gamma``, eq. 69) are set; it may read the
  CC's state ``st`` (:class:`~scc.records.CcState`), the constants ``cc``
  (:class:`~scc.records.CcModel`) and its parameters ``sp``
  (:class:`~scc.schemes.params.SchemeParams`, its options in ``sp.values`` in registry order);
* ``table(sc, world, values)``  optional: constants it derives from the world before a run
  (a 2-D float array, ``sp.table``).

Adding a scheme is one new module here and its entry in ``registry.REGISTRY``; the CLI, the
config validation, the batch engine and the CC pick it up from there. Importing this package
loads only the registry; :func:`get` loads a scheme's module.
"""
from __future__ import annotations

import importlib
from types import ModuleType

from ..scheme_registry import REGISTRY, SchemeSpec, code, names, spec

__all__ = ["REGISTRY", "SchemeSpec", "code", "get", "names", "spec"]


def get(name: str) -> ModuleType:
    """The module of the scheme registered as `name` (its ``plan`` and optional ``table``)."""
    return importlib.import_module(f"{__name__}.{spec(name).name}")
