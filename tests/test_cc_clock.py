"""The CC's clock drivers (cc.clock) on a fake time source, a recording bus and a recording CC."""
import contextlib

import pytest

from cc.clock import (HOUSEKEEPING_PERIOD_S, SLOT_RETRY_S, LockstepClock, RealtimeClock, TimeSource,
                      prelude_time_s, slot_ms, slot_time_s)
from cc.counters import SilCounters
from scc.bus import protocol
from scc.bus import lockstep
from scc.node import ProcessError


class FakeTime:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def source(self) -> TimeSource:
        return TimeSource(monotonic=lambda: self.t, perf_counter=lambda: self.t)


class Bus:
    """Records what is put; the ticks decoded."""

    closed = False

    def __init__(self) -> None:
        self.puts = []

    def put(self, key, payload) -> None:
        self.puts.append((key, payload))

    def connected(self) -> bool:
        return True

    def ticks(self):
        return [(t.slot, t.sub, t.final) for t in self.clock_messages() if isinstance(t, protocol.Tick)]

    def clock_messages(self):
        return [lockstep.decode_clock(p, k, 8) for k, p in self.puts if k == "run/clock"]


class Node:
    """A CC that records what the clock asks of it; each handle() lets ``step`` s of the fake
    wall clock pass (at most its timeout)."""

    def __init__(self, time: FakeTime, ready_after: int = 0, done_after: float = float("inf"),
                 step: float | None = None) -> None:
        self.time, self.ready_after, self.done_after, self.step = time, ready_after, done_after, step
        self.calls, self.streamed, self.timeouts = [], [], []
        self.collecting = None

    def handle(self, timeout):
        self.timeouts.append(timeout)
        self.time.t += timeout if self.step is None else min(self.step, timeout)

    def all_ready(self):
        return self.calls.count("step_fleet") >= self.ready_after

    def waiting_for(self):
        return "UAV_A 1 (arming)"

    def slot_done(self, t):
        return self.time.t >= self.done_after

    def stream(self, time_ms):
        self.streamed.append(time_ms)
        if self.collecting is not None:     # one datagram per stream round, named by its time
            self.collecting.append((1, str(time_ms).encode(), None))

    def poll_heartbeats(self):
        self.calls.append("poll_heartbeats")
        if self.collecting is not None:
            self.collecting.append((2, b"poll", None))

    @contextlib.contextmanager
    def collect(self):
        assert self.collecting is None, "collect inside collect"
        self.collecting = []
        try:
            yield self.collecting
        finally:
            self.collecting = None

    def __getattr__(self, name):       # step_fleet, refresh_views, start_streamer, ...
        return lambda *a: self.calls.append(name)


def _clock(cls, time, slot_s=0.1, subs=4, **kw):
    bus, tally = Bus(), SilCounters()
    clock = cls(slot_s, subs, bus, "run/clock", tally, time.source(), **kw)
    return clock, bus, tally


def test_sim_time_is_slot_plus_sub_ticks():
    assert slot_time_s(3, 5, 10, 0.1) == pytest.approx(0.35)
    assert slot_time_s(3, 5, 10, 0.1) == protocol.tick_time_s(protocol.Tick(3, 5), 0.1, 10)
    assert slot_time_s(7, 0, 10, 0.1) == 7 * 0.1
    assert slot_ms(12, 3, 4, 0.1) == 1275
    assert slot_ms(-1, 2, 4, 0.1) == -50
    assert prelude_time_s(30, 10, 0.1) == pytest.approx(0.3)


def _fly_to_slot_3(clock, bus, node):
    clock.attach(node)
    clock.fly(budget_s=60.0)
    assert bus.ticks() == [(-1, n, False) for n in range(8)]        # two steps of 4 ticks
    assert node.streamed == [25, 50, 75, 100, 125, 150, 175, 200]
    assert clock.prelude_s == pytest.approx(0.2) and clock.now() == clock.prelude_s
    clock.start_mission(0, resumed=False)
    assert clock.flight_s == clock.prelude_s
    bus.puts.clear(), node.streamed.clear()
    clock.begin_slot(3)
    assert clock.now() == pytest.approx(0.2 + 0.3) and node.calls[-1] == "step_fleet"
    clock.tick(3)
    clock.after_close(3)


def test_lockstep_ticks_the_flight_phase_then_each_slot_sub_tick_by_sub_tick():
    """With a bridged endpoint (no step bundles): a tick and a setpoint round per sub-tick."""
    time = FakeTime()
    clock, bus, _ = _clock(LockstepClock, time, step_bundles=False)
    node = Node(time, ready_after=2)
    _fly_to_slot_3(clock, bus, node)
    assert node.calls[-1] == "poll_heartbeats"          # u and the polls at the slot's close
    assert clock.end_slot(3) is None
    assert bus.ticks() == [(3, 0, False), (3, 1, False), (3, 2, False), (3, 3, False)]
    assert node.streamed == [300, 325, 350, 375]
    assert clock.now() == pytest.approx(0.2 + 0.375)
    assert clock.ticks_per_slot == 4


def test_lockstep_sends_the_rest_of_a_slot_as_one_slot_steps_message():
    """Step 0: u at the slot's time and the HEARTBEAT polls; steps 1..3: one setpoint round each
    at (t + s/4) dt; nothing else on the clock after tick (3, 0)."""
    time = FakeTime()
    clock, bus, _ = _clock(LockstepClock, time)
    node = Node(time, ready_after=2)
    _fly_to_slot_3(clock, bus, node)
    assert node.streamed == [] and "poll_heartbeats" not in node.calls   # held for the steps
    assert clock.end_slot(3) is None
    first, steps = bus.clock_messages()
    assert (first.slot, first.sub) == (3, 0)
    assert isinstance(steps, lockstep.SlotSteps) and steps.slot == 3
    assert [(sub, [f for _, f, _ in entries]) for sub, entries in steps.steps] == [
        (0, [b"300", b"poll"]), (1, [b"325"]), (2, [b"350"]), (3, [b"375"])]
    assert clock.now() == pytest.approx(0.2 + 0.375)


def test_lockstep_flight_phase_budget_is_sim_time_and_names_who_is_waited_for():
    time = FakeTime()
    clock, _, _ = _clock(LockstepClock, time)
    clock.attach(Node(time, ready_after=10**6))
    with pytest.raises(ProcessError, match=r"after 1 s of sim time: UAV_A 1 \(arming\)"):
        clock.fly(budget_s=1.0)
    assert clock.now() == pytest.approx(1.1)              # the first step past the budget


def test_lockstep_replays_a_slot_without_its_end_and_names_it_when_out_of_time():
    time = FakeTime()
    clock, bus, tally = _clock(LockstepClock, time, lockstep_timeout_s=10.0)
    node = Node(time, done_after=time.t + SLOT_RETRY_S + 1.0)
    clock.attach(node)
    clock.collect_reports(5)
    assert tally.rejected == {"slot_replayed": 1}
    assert bus.ticks() == [(5, 0, False)] and node.calls == ["replay_slot"]
    never = Node(time)
    clock.attach(never)
    with pytest.raises(ProcessError, match="the sensing reports of slot 6"):
        clock.collect_reports(6)
    assert tally.rejected == {"slot_replayed": 4}         # at 3, 6 and 9 s of the 10


def test_realtime_slot_starts_on_its_deadline():
    time = FakeTime(50.0)
    clock, bus, _ = _clock(RealtimeClock, time)
    node = Node(time, step=0.03)
    clock.attach(node)
    clock.start_mission(0, resumed=False)
    assert clock.flight_s == 0.0
    clock.begin_slot(2)
    assert time.t == pytest.approx(50.2, abs=1e-9) and max(node.timeouts) <= HOUSEKEEPING_PERIOD_S
    assert clock.now() == pytest.approx(0.2)
    assert bus.puts == []                                 # real time publishes no sub-ticks


def test_realtime_deadline_missed_is_counted_and_named():
    time = FakeTime(10.0)
    clock, _, tally = _clock(RealtimeClock, time)
    clock.attach(Node(time))
    clock.start_mission(0, resumed=False)
    time.t = 10.05
    assert clock.end_slot(0) is None                      # u 50 ms into a 100 ms slot
    time.t = 10.25
    miss = clock.end_slot(1)                              # slot 1 started at 10.1: 150 ms
    assert miss == "cc: slot 1 missed its deadline: u ready 150 ms after its start"
    assert tally.deadline_misses == 1
    assert tally.u_ready_ms == pytest.approx([50.0, 150.0])


def test_realtime_resume_starts_its_first_slot_now():
    time = FakeTime(10.0)
    clock, _, tally = _clock(RealtimeClock, time)
    clock.attach(Node(time))
    time.t = 12.5
    clock.restore(prelude_s=0.0, flight_s=1.5, start_slot=40)
    clock.start_mission(40, resumed=True)
    assert clock.flight_s == 1.5 and clock.slot_start(40) == 12.5
    time.t = 12.58
    assert clock.end_slot(40) is None and tally.deadline_misses == 0


def test_realtime_reports_are_taken_until_the_report_deadline_then_closed():
    time = FakeTime(0.0)
    clock, _, tally = _clock(RealtimeClock, time, report_deadline_fraction=0.6)
    node = Node(time, step=0.01)
    clock.attach(node)
    clock.start_mission(0, resumed=False)
    clock.collect_reports(0)                              # the radio never ends the slot
    assert time.t == pytest.approx(0.06) and tally.reports_ms == []
    assert node.calls == ["close_reports"]
    time.t, node.done_after = 0.1, 0.1195
    clock.collect_reports(1)                              # all in 20 ms into slot 1
    assert tally.reports_ms == pytest.approx([20.0])
    assert node.calls == ["close_reports", "close_reports"]
