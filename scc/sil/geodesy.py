"""TEMPORARY re-export shim: the geodesy moved to :mod:`scc.mavlink.geodesy`.

Kept only so that modules not yet converted keep importing ``scc.sil.geodesy``; import
``scc.mavlink.geodesy`` instead. Delete once nothing imports this name.
"""
from scc.mavlink.geodesy import LOCATION_SCALING_FACTOR, Origin  # noqa: F401
