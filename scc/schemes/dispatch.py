"""The compiled dispatch from a scheme code to the registered scheme's ``plan``.

:func:`plan_scheme` passes the code of :class:`~scc.schemes.params.SchemeParams` down a chain
of small inlined functions built from the registry (one link per scheme: "code 0: call this
planner, else pass code - 1 on"), so every planner is a direct call and the slot kernels are
compiled (and cached) once for all registered schemes. The planners themselves are not inlined: each is
compiled on its own, which keeps cc_plan small enough for numba to prune its reference counts.
"""
from __future__ import annotations

import numba

from . import get, names

_INLINE = dict(inline="always", error_model="numpy")


def _chain(planners: tuple):
    """A compiled function (i, t, sp, cc, st, pl) that calls planners[i](t, sp, cc, st, pl)."""
    head = planners[0]
    if len(planners) == 1:
        @numba.njit(**_INLINE)
        def last(i, t, sp, cc, st, pl):
            head(t, sp, cc, st, pl)
        return last
    rest = _chain(planners[1:])

    @numba.njit(**_INLINE)
    def link(i, t, sp, cc, st, pl):
        if i == 0:
            head(t, sp, cc, st, pl)
        else:
            rest(i - 1, t, sp, cc, st, pl)
    return link


_DISPATCH = _chain(tuple(get(name).plan for name in names()))


@numba.njit(cache=True, inline="always", error_model="numpy")
def plan_scheme(t, sp, cc, st, pl):
    """Call the ``plan`` of scheme number sp.code (see :mod:`scc.schemes`)."""
    _DISPATCH(sp.code, t, sp, cc, st, pl)
