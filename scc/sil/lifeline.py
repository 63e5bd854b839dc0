"""A SIL process dies with the process that started it (Linux ``PR_SET_PDEATHSIG``).

Used in every child the launcher starts, whether by ``exec`` (:mod:`scc.sil.supervisor`) or by
``fork`` (:mod:`scc.sil.forkserver`), so that a ``kill -9`` of ``scc sil`` leaves no process
behind: the fork server dies with the supervisor and the services it forked die with it.
"""
from __future__ import annotations

import ctypes
import os
import signal

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """In a child: get SIGKILL when `parent` (the process that started it) dies, however it
    dies; a child whose parent already died before this call exits at once with code 1."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the children outlive a killed parent
        pass
    if os.getppid() != parent:         # the parent died before prctl: do not start at all
        os._exit(1)
