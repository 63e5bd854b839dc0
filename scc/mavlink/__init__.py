"""The project's one MAVLink stack: every node (CC, vehicles, payload, bridge, GCS output)
packs and parses with pymavlink's ``MAVLink`` object and nothing else.

A node is a :class:`~scc.mavlink.node.Node`: a ``MAVLink`` object (MAVLink 2, robust
parsing) whose ``file`` is an :class:`~scc.mavlink.outbox.Outbox`, so that
``node.mav.<message>_send(...)`` packs a frame (sequence number, signature) and the caller moves
what was sent (:meth:`Node.take`) as one datagram over its transport, and a
:class:`~scc.mavlink.receive.Receiver` that parses datagrams with the same pymavlink object and
counts what it refuses (``bad_crc``, ``unsigned``, ``bad_signature``, ``replayed``,
``unknown_id``, ``bad_frame``). Transports are pymavlink's shape (an object with ``mav``,
``write(bytes)``): :mod:`scc.mavlink.zenoh` (the CC's link to one vehicle over Zenoh) and
:mod:`scc.mavlink.mavconn` (pymavlink's own UDP and TCP connections).

Modules, one concept each:

=====================  ===================================================================
``ids``                system/component ids, message ids, type masks, ArduCopter modes, limits
``fields``             float32 rounding and the checks of field values
``outbox``             where a node's frames wait for the caller to move them
``receive``            parsing datagrams or a stream, with the reject counters
``node``               a MAVLink object bound to an outbox (and a key), with its receiver
``signing``            MAVLink 2 signing: key files, ``secure``, the replay-safe check
``heartbeat``          a vehicle's and a ground station's HEARTBEAT
``commands``           COMMAND_LONG (arm, mode, sensing request) and COMMAND_ACK
``setpoints``          the CC's acceleration target (eq. 11) and its decoding
``statustext``         STATUSTEXT chunking, re-assembly and rate limiting
``ranging``            the sensing report (eq. 2, 8): its frames, parts and assembler
``truth``              a SITL's ground truth (SIM_STATE, HIL_STATE_QUATERNION)
``geodesy``            the scenario plane on the globe, as ArduPilot places it
``zenoh``, ``mavconn``  transports
=====================  ===================================================================

The mapping of the paper's quantities to messages is in ``docs/mavlink.md``.
"""
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402  (after MAVLINK20: mavutil picks its dialect on import)

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":   # mavutil was imported before this package
    mavutil.set_dialect(mavutil.current_dialect)

