"""TEMPORARY re-export shim: MAVLink signing moved to :mod:`scc.mavlink.signing`.

Kept only so that modules not yet converted keep importing ``scc.sil.signing``; import
``scc.mavlink.signing`` instead. Delete once nothing imports this name.
"""
from scc.mavlink.signing import (  # noqa: F401
    KEY_FILE_FORMAT, KeyFileError, KeyRing, is_signed, key_of, now_timestamp, secure)
