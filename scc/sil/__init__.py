"""scc/sil: what the SIL processes share (Zenoh keys and transport, MAVLink mapping, launcher,
process graph).

Every SIL process speaks MAVLink 2: pymavlink's ``mavutil`` picks its dialect when it is first
imported, from the ``MAVLINK20`` environment variable, so it is set here before anything below
imports it.
"""
import os

os.environ.setdefault("MAVLINK20", "1")
