"""The vehicle's autopilot: a MAVLink 2 component (id 1) that behaves like ArduCopter or PX4.

Bytes in, bytes out; independent of the transport (the caller moves the bytes) and of the
physics (the caller flies :attr:`Autopilot.guidance` and reports back with
:meth:`Autopilot.observe`). What each flavour does is documented per message in
``docs/mavlink.md`` and held by its flavour object (:mod:`scc.flavours`); the references are
ArduCopter's ``GCS_Mavlink.cpp`` / ``mode*.cpp`` and PX4's ``Commander.cpp`` /
``mavlink_receiver.cpp``.

:class:`Autopilot` composes its parts and routes each frame to the one that handles it:

* :class:`~uav_sim.commands.CommandHandler`: COMMAND_LONG / COMMAND_INT / SET_MODE and acks;
* :class:`~uav_sim.modes.ModeMachine`: modes, arming, take-off, failsafe, guidance;
* :class:`~uav_sim.setpoints.SetpointIntake`: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT;
* :class:`~uav_sim.messaging.MessageScheduler`: HEARTBEAT, streams, message requests;
* :class:`~uav_sim.param_protocol.ParamProtocol`: the parameter protocol;
* :class:`~uav_sim.mission_protocol.MissionProtocol`: the mission protocol (its own store);
* :mod:`uav_sim.services`: TIMESYNC, the MAVLink FTP NAK;
* :class:`~uav_sim.signing_setup.SigningSetup`: SETUP_SIGNING (the signing key).

Two clocks
    ``now`` is the autopilot's flight clock (setpoint and failsafe timers, physics): the wall
    clock of a free-running vehicle, the SIL's simulated time for a clocked one once it
    ticks. ``wall`` is the wall clock of housekeeping (HEARTBEAT, streams, rate limits).

Guidance log
    Every change of :attr:`guidance` is appended to :attr:`guidance_log` with the flight-clock
    time it takes effect; the vehicle drains it with :meth:`take_guidance_log` to integrate
    piecewise.

Frames
    The autopilot is one :class:`~scc.mavlink.node.Node` (sysid, 1): its parts send with
    pymavlink (``mav.<message>_send``) into the node's outbox, and :meth:`Autopilot.handle` /
    :meth:`Autopilot.poll` take what was sent, once, at their end: packing order, so sequence
    numbers and signing timestamps go out increasing. Frames sent between two calls (a failsafe
    noticed by the vehicle's tick, the HEARTBEAT of a take-off's end) go out with the next one.

Bad input never raises: everything dropped or refused is counted in :attr:`counters`.
"""
from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

from scc.flavours import Flavour
from scc.flavours.base import ModeSpec
from scc.mavlink.geodesy import Origin
from scc.mavlink.ids import AUTOPILOT_COMPONENT_ID, BROADCAST_ID, Message
from scc.mavlink.node import Node

from . import services
from .commands import CommandHandler
from .component import REJECT_REASONS, Component
from .flight import Guidance
from .guidance import Setpoint
from .messaging import MessageScheduler
from .mission_protocol import MissionProtocol
from .modes import ModeMachine
from .param_protocol import ParamProtocol
from .params import ParamTable
from .setpoints import SetpointIntake
from .signing_setup import SigningSetup
from .telemetry import Identity, TelemetryEncoder, VehicleState

__all__ = ["Autopilot", "AutopilotSetup", "REJECT_REASONS", "SILENT_MESSAGES", "Setpoint"]

#: Messages a GCS sends that need no action (HEARTBEAT, SYSTEM_TIME: the SIL clock is not
#: a MAVLink message, see docs/sil.md).
SILENT_MESSAGES = frozenset({"HEARTBEAT", "SYSTEM_TIME"})


@dataclass(frozen=True)
class AutopilotSetup:
    """What an autopilot is built from: flavour, ids, where home is, parameter values (SI)."""

    flavour: Flavour
    sysid: int
    origin: Origin
    home_ne: tuple[float, float]
    params: dict[str, float]
    stream_phase: float = 0.0
    """When its HEARTBEAT and streams go out, as a fraction of their interval (the vehicles of a
    fleet booted at different times): see :class:`~uav_sim.telemetry.StreamSchedule`."""


class Autopilot:
    """The autopilot component of one simulated vehicle.

    :attr:`node` is the MAVLink component (sysid, 1): one pymavlink object that packs into its
    outbox and parses what comes in (``node.sign(key)`` turns MAVLink 2 signing on for both).
    """

    def __init__(self, setup: AutopilotSetup, boot_wall_s: float, boot_now_s: float) -> None:
        self.setup = setup
        self.flavour, self.sysid = setup.flavour, setup.sysid
        self.node = Node(self.sysid, AUTOPILOT_COMPONENT_ID)
        mav = self.node.mav
        telemetry = TelemetryEncoder(mav, Identity(
            self.flavour, self.sysid, setup.origin, setup.home_ne, boot_wall_s))
        self.core = Component(self.flavour, self.sysid, mav, ParamTable(self.flavour, setup.params),
                              telemetry)
        self.modes = ModeMachine(self.core, boot_now_s)
        self.messages = MessageScheduler(self.core, self.modes.send_heartbeat, boot_wall_s,
                                         setup.stream_phase)
        self.commands = CommandHandler(self.core, self.modes, self.messages)
        self.setpoints = SetpointIntake(self.core, self.modes)
        self.param_protocol = ParamProtocol(self.core, self._params_changed)
        self.missions = MissionProtocol(self.core, setup.origin.to_global_e7(*setup.home_ne),
                                        setup.origin.alt_m)
        mp = self.missions
        self._handlers: dict[str, Callable[[Message, float, float], None]] = {
            "COMMAND_LONG": self.commands.on_command,
            "COMMAND_INT": self.commands.on_command,
            "SET_MODE": self.commands.on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self.setpoints.on_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self.setpoints.on_global,
            "PARAM_REQUEST_LIST": self.param_protocol.on_request_list,
            "PARAM_REQUEST_READ": self.param_protocol.on_request_read,
            "PARAM_SET": self.param_protocol.on_set,
            "REQUEST_DATA_STREAM": self.messages.on_request_data_stream,
            "TIMESYNC": partial(services.on_timesync, self.core),
            "FILE_TRANSFER_PROTOCOL": partial(services.on_ftp, self.core),
            "MISSION_REQUEST_LIST": mp.on_request_list, "MISSION_REQUEST_INT": mp.on_request,
            "MISSION_REQUEST": mp.on_request, "MISSION_COUNT": mp.on_count,
            "MISSION_ITEM_INT": mp.on_item, "MISSION_ITEM": mp.on_item,
            "MISSION_CLEAR_ALL": mp.on_clear_all, "MISSION_ACK": mp.on_ack,
            "SETUP_SIGNING": SigningSetup(self.core, self.modes).on_setup_signing,
        }

    # --- the parts' state, as the vehicle and the tests read it ----------------------------------
    params = property(lambda self: self.core.params)
    telemetry = property(lambda self: self.core.telemetry)
    statustext = property(lambda self: self.core.statustext)
    armed = property(lambda self: self.modes.armed)
    mode = property(lambda self: self.modes.mode)
    in_failsafe = property(lambda self: self.modes.in_failsafe)
    guidance = property(lambda self: self.modes.guidance)
    guidance_log = property(lambda self: self.modes.guidance_log)

    @property
    def setpoint(self) -> Setpoint | None:
        return self.modes.targets.setpoint

    @property
    def last_accel_slot_ms(self) -> int | None:
        """time_boot_ms of the last accepted acceleration-only target (the CC's slot)."""
        return self.modes.targets.last_accel_slot_ms

    @property
    def counters(self) -> dict[str, int]:
        """Everything rejected or dropped, by reason (parser errors included)."""
        return {**self.node.counters, **self.core.counts}

    @property
    def mode_spec(self) -> ModeSpec:
        return self.modes.mode_spec

    @property
    def taking_off(self) -> bool:
        """A take-off is climbing to its height."""
        return self.modes.targets.takeoff is not None

    @property
    def in_mission_mode(self) -> bool:
        """Armed in GUIDED / OFFBOARD."""
        return self.modes.in_mission_mode

    # --- vehicle-facing API ------------------------------------------------------------------------
    def rebooted(self, boot_wall_s: float, boot_now_s: float) -> "Autopilot":
        """This autopilot booted again, as after MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: what lives
        in its storage is kept (the parameter values, the signing key and a signing clock that
        never goes back), everything else is afresh: a new boot time, disarmed, the flavour's
        boot mode, no targets, the streams of its parameters (message intervals set by a ground
        station are gone), no counters."""
        setup = replace(self.setup, params=self.core.params.values())
        fresh = Autopilot(setup, boot_wall_s=boot_wall_s, boot_now_s=boot_now_s)
        old = self.node.mav.signing
        if old.sign_outgoing:
            fresh.node.sign(old.secret_key, old.link_id)
            fresh.node.mav.signing.timestamp = max(fresh.node.mav.signing.timestamp, old.timestamp)
        return fresh

    def start(self, state: VehicleState, now: float) -> None:
        """The airframe as the autopilot finds it when it boots (in the air after an in-flight
        reboot), and the guidance that follows (disarmed in the air: it falls)."""
        self.modes.observe(state, now)
        self.modes.update_guidance(now)

    def observe(self, state: VehicleState, now: float) -> None:
        """The vehicle's state after its latest physics step (take-off, landing, RTL progress)."""
        self.modes.observe(state, now)

    def rebase(self, now: float) -> None:
        """The flight clock switched (a clocked vehicle's first tick): restart its timers."""
        self.modes.rebase(now)

    def check_failsafe(self, now: float, wall: float) -> None:
        """Setpoint loss: ArduCopter's guided timeout / PX4's offboard loss (COM_OF_LOSS_T)."""
        self.modes.check_failsafe(now, wall)

    def take_guidance_log(self) -> list[tuple[float, Guidance]]:
        """Guidance changes since the last call, with their flight-clock times."""
        log, self.modes.guidance_log = self.modes.guidance_log, []
        return log

    def send_heartbeat(self) -> None:
        """Send a HEARTBEAT now (the flavour's MAV_AUTOPILOT, base_mode and custom_mode); it
        goes out with the next :meth:`handle` / :meth:`poll`."""
        self.modes.send_heartbeat()

    def handle(self, data: bytes, now: float, wall: float) -> list[bytes]:
        """MAVLink bytes in -> anything sent since the last call, then the immediate replies."""
        self.modes.check_failsafe(now, wall)
        for msg in self.node.parse(data):
            self._dispatch(msg, now, wall)
        return self.node.take()

    def poll(self, now: float, wall: float) -> list[bytes]:
        """Frames due at ``wall`` (HEARTBEAT, streams, a mission upload's re-request) after those
        sent since the last call (failsafe notice).

        O(1) when nothing is due: two comparisons and a length check.
        """
        self.modes.check_failsafe_if_due(now, wall)
        self.missions.check_transfer(wall)
        if not self.node.outbox and self.messages.idle(wall):
            return []
        self.messages.send_due(wall)
        return self.node.take()

    # --- routing ------------------------------------------------------------------------------------
    def _dispatch(self, msg: Message, now: float, wall: float) -> None:
        kind = msg.get_type()
        if kind in SILENT_MESSAGES:
            return
        handler = self._handlers.get(kind)
        if handler is None:
            self.core.count("unhandled_message")
            return
        if not self._accepts_source(msg) or not self._addressed_to_me(msg):
            return
        frames = self.node.outbox.frames
        start = len(frames)
        try:
            handler(msg, now, wall)
        except (ValueError, OverflowError, struct.error):   # hostile field values
            self.core.count("bad_param")
            del frames[start:]                    # a refused message sends nothing, not half

    def _accepts_source(self, msg: Message) -> bool:
        """SYSID_ENFORCE: only the GCS system id commands the vehicle (else any system)."""
        params = self.core.params
        if params["gcs_enforce"] and msg.get_srcSystem() != int(params["gcs_sysid"]):
            self.core.count("wrong_sysid")
            return False
        return True

    def _addressed_to_me(self, msg: Message) -> bool:
        target = getattr(msg, "target_system", BROADCAST_ID)
        if target not in (BROADCAST_ID, self.sysid):
            self.core.count("wrong_sysid")
            return False
        component = getattr(msg, "target_component", BROADCAST_ID)
        if component not in (BROADCAST_ID, AUTOPILOT_COMPONENT_ID):
            self.core.count("other_component")       # e.g. the ranging payload (158): not ours
            return False
        return True

    def _params_changed(self, now: float, wall: float) -> None:
        """A PARAM_SET: stream rates and the guidance's speed limits may have changed."""
        self.messages.reschedule(wall)
        self.modes.update_guidance(now)
