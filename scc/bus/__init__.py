"""scc/bus: the Zenoh network every SIL process joins: its keys (:mod:`.keys`), the session
and its helpers (:mod:`.session`), the non-MAVLink payloads (:mod:`.protocol`) and who may
say what (:mod:`.access`)."""
