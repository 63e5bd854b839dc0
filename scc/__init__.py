"""scc: the models of the paper, the batch engine, and what the SIL processes share (MAVLink, the
Zenoh bus, autopilot flavours) with the launcher of `scc sil`.

Compiled model code is cached on disk by numba, which only checks the timestamp of the file a
compiled function is defined in, not of the helpers it inlines from other files. So that an edited
model can never run from a stale cache, the cache directory is keyed by a hash of this package's
sources, its models and its schemes (unless NUMBA_CACHE_DIR is set already).
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path


def _numba_cache_dir() -> str:
    digest = hashlib.sha256()
    here = Path(__file__).parent
    for path in sorted([*here.glob("*.py"), *here.glob("models/*.py"), *here.glob("schemes/*.py")]):
        digest.update(str(path.relative_to(here)).encode())
        digest.update(path.read_bytes())
    root = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "scc-uav" / "numba"
    return str(root / digest.hexdigest()[:16])


os.environ.setdefault("NUMBA_CACHE_DIR", _numba_cache_dir())
