"""The scheme's parameters as the kernels take them (:class:`SchemeParams`), built from the
scenario and the world before a run."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..models.blocklength import per_link_target, q_inverse
from ..config import Scenario
from ..world import World
from . import code, get, spec


class SchemeParams(NamedTuple):
    """The scheme (its code in :mod:`scc.scheme_registry`) and the parameters every scheme may
    read; `values` holds the scheme's own options in the order of its registry entry's
    ``options``, `table` what the scheme derives from the world before the run (its ``table``;
    empty by default)."""

    code: int
    lam2: float                 # lambda^2 of eq. (50)
    interval: int               # periodic scheme's interval, slots
    p_req: float                # P_req^(c) of eq. (52)
    q_inv: float                # Q^-1(1 - P_req^(1/3)): the equal per-link target of eq. (52)
    lookahead: int              # slots of open-loop look-ahead the scheme needs (Plan.ahead)
    values: np.ndarray          # (n_options,) float64, the scheme's options
    table: np.ndarray           # 2-D float64, the scheme's derived constants


def parameters(sc: Scenario, world: World) -> SchemeParams:
    """The :class:`SchemeParams` of scenario `sc`'s scheme (``sc.scheme``) in `world` (built
    from the same scenario)."""
    s = sc.scheme
    entry = spec(s.name)
    values = np.array([float(s.options.get(k, v)) for k, v in entry.options.items()], dtype=float)
    module = get(s.name)
    table = module.table(sc, world, values) if hasattr(module, "table") else np.zeros((0, 0))
    return SchemeParams(code(s.name), float(s.scaling_factor) ** 2, int(s.periodic_interval_slots),
                        float(s.success_rate), q_inverse(1.0 - per_link_target(s.success_rate)),
                        entry.lookahead, values, np.ascontiguousarray(table, dtype=float))
