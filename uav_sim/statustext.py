"""TEMPORARY re-export shim: STATUSTEXT rate limiting moved to :mod:`scc.mavlink.statustext`.

Kept only so that ``uav_sim.autopilot`` keeps importing ``.statustext``; import
``scc.mavlink.statustext`` instead. Delete once nothing imports this name.
"""
from scc.mavlink.statustext import BURST, REFILL_S, StatusTextLimiter  # noqa: F401
