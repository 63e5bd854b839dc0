"""Timed events of a scenario: the ``events:`` list of a scenario file.

An event starts at ``at_s`` seconds of sim time, lasts ``duration_s`` (default: to the end of the
run) and has exactly one kind, written as a key holding the kind's parameters::

    events:
      - {at_s: 30, duration_s: 8, command_outage: {uav: 4}}
      - {at_s: 20, duration_s: 40, burst_loss: {uav: 2, p: 0.1, r: 0.3}}
      - {at_s: 5, during: takeoff, gcs_mode: {uav: 1, mode: LOITER}}

Time is the SIL's sim time. ``during: mission`` (the default) counts from slot 0: an event's
window [at_s, at_s + duration_s) holds the sensing reports of slot t when they cross, at t Δt
(right after the slot's tick and request), and a command datagram when the SIL tick it follows,
(t + s/subs) Δt, is in it, so one window means one time for every link. (The paper labels slot
t by its end, (t + 1) Δt, as ``faults.blocked_links`` does: its "blocked during 63-72 s" is
``at_s: 62, duration_s: 10``.) ``during: takeoff`` counts from the first tick of the flight phase
before slot 0 (vehicle events only).

Kinds, by who acts (docs/scenarios.md has the table):

* the radio, on sensing links (the batch engine models these too): ``sensing_block``,
  ``sensing_loss``, ``beacon_silent``, ``burst_loss`` with ``link: sensing``; a sensing event
  names a UAV_A (``uav``: its three links) or a beacon (``beacon``: UAV_B i's link to its BS,
  so the report part of every UAV_A ranging to it);
* the radio, on command links and everything (SIL only): ``command_outage``, ``command_loss``,
  ``command_latency`` (real time only: it delays wall-clock delivery), ``burst_loss`` with
  ``link: command``, ``radio_blackout`` (every report, command and telemetry frame);
* the vehicle (SIL only): ``vehicle_crash`` (its process dies), ``autopilot_reboot`` (the
  autopilot is down for ``duration_s``, then boots afresh), ``gcs_mode`` (another ground
  station switches the vehicle to ``mode``).

Burst loss is the two-state Gilbert-Elliott channel with its parameters named as in the
literature: per slot the chain goes from the good state G to the bad state B with probability
``p`` and back with ``r``; a frame crosses with probability ``k`` in G and ``h`` in B (defaults
k = 1, h = 0: Gilbert's model). The chain starts in G at the event's start.
"""
from __future__ import annotations

from typing import Literal

from pydantic import Field, model_serializer, model_validator

from .schema import Strict


class _Link(Strict):
    """A sensing target: UAV_A ``uav``'s three links, or UAV_B ``beacon``'s link to its BS."""

    uav: int | None = Field(None, ge=1, description="UAV_A, 1-based")
    beacon: int | None = Field(None, ge=1, description="UAV_B, 1-based (its link to the BS)")

    @model_validator(mode="after")
    def _one_target(self):
        if (self.uav is None) == (self.beacon is None):
            raise ValueError("name exactly one of uav, beacon")
        return self


class SensingBlock(_Link):
    """The target's sensing links deliver nothing."""


class SensingLoss(_Link):
    """Each report part on the target's links is lost with ``probability`` (on top of fading)."""

    probability: float = Field(ge=0, le=1)


class BurstLoss(_Link):
    """Gilbert-Elliott loss on a link (see the module docstring)."""

    link: Literal["sensing", "command"] = "sensing"
    p: float = Field(gt=0, le=1, description="P(G -> B) per slot")
    r: float = Field(gt=0, le=1, description="P(B -> G) per slot")
    k: float = Field(1.0, ge=0, le=1, description="P(a frame crosses | G)")
    h: float = Field(0.0, ge=0, le=1, description="P(a frame crosses | B)")

    @model_validator(mode="after")
    def _command_by_uav(self):
        if self.link == "command" and self.uav is None:
            raise ValueError("a command link is a UAV_A's: name its uav")
        return self

    @property
    def stationary_bad(self) -> float:
        """P(B) of the stationary chain: p / (p + r)."""
        return self.p / (self.p + self.r)

    @property
    def stationary_loss(self) -> float:
        """The stationary loss probability: (1 - k) P(G) + (1 - h) P(B)."""
        bad = self.stationary_bad
        return (1 - self.k) * (1 - bad) + (1 - self.h) * bad

    @property
    def mean_burst_slots(self) -> float:
        """The mean sojourn in B, in slots: 1 / r."""
        return 1.0 / self.r


class _Uav(Strict):
    uav: int = Field(ge=1, description="UAV_A, 1-based")


class CommandOutage(_Uav):
    """UAV_A ``uav``'s command link (CC -> vehicle) carries nothing."""


class CommandLoss(_Uav):
    """Each CC -> vehicle datagram of UAV_A ``uav`` is lost with ``probability``."""

    probability: float = Field(ge=0, le=1)


class CommandLatency(_Uav):
    """Each CC -> vehicle datagram waits ``latency_ms`` plus a uniform jitter in
    [-jitter_ms, jitter_ms] (never below zero); real time only."""

    latency_ms: float = Field(ge=0, le=60_000)
    jitter_ms: float = Field(0.0, ge=0, le=60_000)

    def delay_s(self, u: float) -> float:
        """The delay of one datagram, in s, from a uniform ``u`` in [0, 1)."""
        return max(0.0, self.latency_ms + (2.0 * u - 1.0) * self.jitter_ms) / 1000.0


class RadioBlackout(Strict):
    """Every link of the radio carries nothing: reports, commands, telemetry."""


class BeaconSilent(Strict):
    """UAV_B ``beacon`` stops answering two-way ranging: no UAV_A ranging to it gets a range."""

    beacon: int = Field(ge=1)


class VehicleCrash(_Uav):
    """UAV_A ``uav``'s vehicle process dies (``sil.restart: on-failure`` starts it again)."""


class AutopilotReboot(_Uav):
    """UAV_A ``uav``'s autopilot reboots: silent for the event's duration, then it boots
    disarmed in its default mode, as after MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN."""


class GcsMode(_Uav):
    """Another ground station switches UAV_A ``uav`` to ``mode`` (a mode of the flavour)."""

    mode: str = Field(min_length=1, max_length=32)


KINDS: dict[str, type[Strict]] = {
    "sensing_block": SensingBlock, "sensing_loss": SensingLoss, "beacon_silent": BeaconSilent,
    "burst_loss": BurstLoss, "command_outage": CommandOutage, "command_loss": CommandLoss,
    "command_latency": CommandLatency, "radio_blackout": RadioBlackout,
    "vehicle_crash": VehicleCrash, "autopilot_reboot": AutopilotReboot, "gcs_mode": GcsMode,
}
VEHICLE_KINDS = ("vehicle_crash", "autopilot_reboot", "gcs_mode")
INSTANT_KINDS = ("vehicle_crash", "gcs_mode")
"""Events that happen at ``at_s`` and end there (expectations count from it)."""
REBOOT_DEFAULT_S = 3.0
"""How long a rebooting autopilot stays silent when the event gives no duration."""


class Event(Strict):
    """One timed event: when, for how long, and exactly one kind."""

    at_s: float = Field(ge=0, description="start, in s of sim time from the start of its phase")
    duration_s: float | None = Field(None, gt=0, description="default: to the end of the run")
    during: Literal["mission", "takeoff"] = "mission"
    sensing_block: SensingBlock | None = None
    sensing_loss: SensingLoss | None = None
    beacon_silent: BeaconSilent | None = None
    burst_loss: BurstLoss | None = None
    command_outage: CommandOutage | None = None
    command_loss: CommandLoss | None = None
    command_latency: CommandLatency | None = None
    radio_blackout: RadioBlackout | None = None
    vehicle_crash: VehicleCrash | None = None
    autopilot_reboot: AutopilotReboot | None = None
    gcs_mode: GcsMode | None = None

    @model_validator(mode="after")
    def _one_kind(self):
        given = [name for name in KINDS if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one kind ({', '.join(KINDS)}), got "
                             + (", ".join(given) if given else "none"))
        if self.during == "takeoff" and self.kind not in VEHICLE_KINDS:
            raise ValueError(f"during: takeoff is for vehicle events ({', '.join(VEHICLE_KINDS)}), "
                             f"not {self.kind}")
        if self.kind in INSTANT_KINDS and self.duration_s is not None:
            raise ValueError(f"a {self.kind} happens at at_s and has no duration (what follows is "
                             f"the system's answer to it)")
        return self

    @model_serializer(mode="wrap")
    def _only_its_kind(self, handler):
        """Dumped as written: the one kind, not ten nulls beside it."""
        return {k: v for k, v in handler(self).items() if k not in KINDS or v is not None}

    @property
    def kind(self) -> str:
        return next(name for name in KINDS if getattr(self, name) is not None)

    @property
    def body(self) -> Strict:
        """The kind's parameters."""
        return getattr(self, self.kind)

    def end_s(self, run_end_s: float) -> float:
        """Where the window ends (exclusive): at_s + duration_s, or the run's end; a reboot
        without a duration lasts :data:`REBOOT_DEFAULT_S`; an instant event ends at at_s."""
        if self.kind in INSTANT_KINDS:
            return self.at_s
        if self.duration_s is not None:
            return self.at_s + self.duration_s
        if self.kind == "autopilot_reboot":
            return self.at_s + REBOOT_DEFAULT_S
        return max(run_end_s, self.at_s)

    def active(self, time_s: float, run_end_s: float) -> bool:
        """Is the event on at sim time ``time_s`` (of its phase)?"""
        return self.at_s <= time_s < self.end_s(run_end_s)

    @property
    def link_only(self) -> bool:
        """Does the batch engine model it: a sensing-link event."""
        return (self.kind in ("sensing_block", "sensing_loss", "beacon_silent")
                or (self.kind == "burst_loss" and self.burst_loss.link == "sensing"))


def check_events(events: list[Event], n_uav: int, n_beacon: int, run_end_s: float,
                 takeoff_end_s: float) -> None:
    """Every event names things that exist and starts inside the run; ValueError names the
    event (``events[i]``) and the field."""
    for i, ev in enumerate(events):
        where, body = f"events[{i}].{ev.kind}", ev.body
        uav, beacon = getattr(body, "uav", None), getattr(body, "beacon", None)
        if uav is not None and uav > n_uav:
            raise ValueError(f"{where}.uav: UAV_A {uav} does not exist (N_A = {n_uav})")
        if beacon is not None and beacon > n_beacon:
            raise ValueError(f"{where}.beacon: UAV_B {beacon} does not exist (N_B = {n_beacon})")
        end = run_end_s if ev.during == "mission" else takeoff_end_s
        if ev.at_s >= end:
            phase = (f"the run ({run_end_s:g} s)" if ev.during == "mission"
                     else f"the flight phase (sil.flight_timeout_s = {takeoff_end_s:g} s)")
            raise ValueError(f"events[{i}].at_s: {ev.at_s:g} s is outside {phase}")


def batch_refusal(events: list[Event]) -> str | None:
    """Why the batch engine cannot run these events (the first it does not model), or None."""
    for i, ev in enumerate(events):
        if not ev.link_only:
            return (f"events[{i}] {ev.kind}: the batch engine models sensing-link events only "
                    f"(sensing_block, sensing_loss, beacon_silent, burst_loss on a sensing link); "
                    f"run this scenario in the SIL (scc sil, scc check)")
    return None


def lockstep_refusal(events: list[Event]) -> str | None:
    """Why a lockstep run cannot honour these events, or None."""
    for i, ev in enumerate(events):
        if ev.kind == "command_latency":
            return (f"events[{i}] command_latency: latency delays wall-clock delivery and "
                    f"lockstep has none; run it with --realtime")
    return None
