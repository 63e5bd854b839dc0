"""The batch engine: a scenario run for N slots under one scheme, compiled slot loop.

It simulates exactly what the SIL does (true state with process noise, measured ranges and
sensors, ML estimation, Rayleigh draws, blocklength, success draws) from the named streams of
:mod:`scc.streams`, calling the per-role slot functions of :mod:`scc.slot` (inlined into one compiled loop).
Random numbers are drawn per chunk of slots straight into preallocated stream-major buffers
(one contiguous (chunk, width) block per stream), so memory stays flat in the number of slots
when traces are off. Runs that draw the same streams (the same seed and stream layout: a sweep's
points) can share each chunk's draws (:func:`run_many`), every one still exactly its own run.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numba
import numpy as np

from . import streams, trace
from .cc_core import CcCore
from .config import ConfigError, Scenario
from .events import batch_refusal
from .link_faults import SensingFaults
from .models.dynamics import step_truth
from .metrics import Metrics
from .records import Draws, Truth, UeModel
from .slot import cc_close, cc_plan, link_delivery, position_errors, ue_errors, vehicle_sense
from .tally import count_errors, count_plan
from .trace import record_errors, record_slot, record_state
from .world import World


@dataclass
class RunStreams:
    """Every random stream of a run, named after its physical source (1-based indices)."""

    process: list[streams.Stream]
    sensor: list[streams.Stream]
    fading: list[streams.Stream]
    transmission: list[streams.Stream]
    ue: list[streams.Stream]

    @classmethod
    def for_world(cls, world: World, seed: int) -> "RunStreams":
        n_s = world.serving.shape[1]
        return cls(
            [streams.process_noise(seed, j + 1) for j in range(world.n_uav)],
            [streams.sensor_noise(seed, j + 1) for j in range(world.n_uav)],
            [streams.fading(seed, i + 1) for i in range(world.n_beacon)],
            [streams.transmission(seed, j + 1) for j in range(world.n_uav)],
            [streams.ue_ranging(seed, m + 1, n_s) for m in range(world.n_ue)],
        )

    def groups(self) -> tuple[list[streams.Stream], ...]:
        return self.process, self.sensor, self.fading, self.transmission, self.ue

    def take(self, n: int):
        """The next n slots of every stream, slot-major: (n, n_streams, width) per group."""
        def stack(ss):
            return np.ascontiguousarray(np.stack([s.take(n) for s in ss], axis=1))
        return (stack(self.process), stack(self.sensor), stack(self.fading)[:, :, 0],
                stack(self.transmission), stack(self.ue))

    def buffers(self, chunk: int) -> tuple[np.ndarray, ...]:
        """Stream-major buffers for `chunk` slots: (n_streams, chunk, width) per group."""
        return tuple(np.empty((len(g), chunk, g[0].width)) for g in self.groups())

    def fill(self, bufs: tuple[np.ndarray, ...], n: int) -> tuple[np.ndarray, ...]:
        """Draw the next n slots of every stream into bufs[g][i, :n] (no intermediate copies)."""
        for group, buf in zip(self.groups(), bufs):
            for i, stream in enumerate(group):
                stream.fill(buf[i, :n])
        return bufs


@dataclass
class Result:
    metrics: Metrics
    traces: dict[str, np.ndarray] | None = None
    world: World | None = field(default=None, repr=False)
    metrics_at: list[Metrics] = field(default_factory=list)   # one per threshold of count_at


_INLINE = dict(cache=True, inline="always", error_model="numpy")


@numba.njit(**_INLINE)
def _sense(s, truth, tu, sz, keep, pl, x, cl, delivered):
    """Slot s of the chunk: the three links of every scheduled UAV_A deliver or drop (link
    emulator) and, when all deliver, its report is what the CC receives (vehicle)."""
    phi, ps = pl.phi, pl.ps
    success, ranges, kin = cl.success, cl.ranges, cl.kin
    hps, tri_beacons = truth.hps, truth.tri_beacons
    for j in range(phi.shape[0]):
        success[j] = False
        if phi[j]:
            link_delivery(ps[j], tu[j, s], keep[s, j], delivered)
            success[j] = delivered[0] and delivered[1] and delivered[2]
            if success[j]:
                vehicle_sense(x[j], hps[j], tri_beacons[j], truth.sigma_d, truth.sigma_v,
                              truth.sigma_a, sz[j, s], ranges[j], kin[j])


@numba.njit(cache=True, error_model="numpy")
def run_chunk(t0, n, sp, cc, truth, ue, draws, keep, blocked, x, st, pl, cl, tally, tr):
    """Slots t0 .. t0+n-1 of a run: the CC plans (cc_plan), the scheduled links deliver or
    drop, the CC closes the slot (cc_close), the slot is counted (count_plan), every UAV_A moves
    (eq. 11) and the UEs fix their positions (ue_errors, count_errors).

    Random draws are stream-major: draws.process[j, s] is slot s of UAV_A j's process-noise
    stream, etc.; keep[s, j, k] is the factor of the scenario's faults and link events on P^(s)
    of link k of UAV_A j in slot s, blocked[s, j] whether one of them blocks it (the trace).
    """
    n_a = x.shape[0]
    m_ue = ue.ues.shape[0]
    wz, sz, fade, tu, uz = draws.process, draws.sensor, draws.fading, draws.transmission, draws.ue
    a, b, l_w, u = truth.a, truth.b, truth.l_w, cl.u
    n_b = fade.shape[0]
    delivered = np.zeros(3, np.bool_)
    x_new = np.zeros(6)
    err = np.zeros(m_ue)
    pos = np.zeros(n_a)
    gains = np.zeros(n_b)
    z_ue = np.zeros((m_ue, uz.shape[2]))
    for s in range(n):
        for i in range(n_b):
            gains[i] = fade[i, s, 0]
        cc_plan(t0 + s, sp, cc, st, gains, pl)
        _sense(s, truth, tu, sz, keep, pl, x, cl, delivered)
        cc_close(cc, st, cl)
        count_plan(tally, pl, cl.success, cc.mse_req)
        if tr.on:
            record_slot(s, pl, cl, blocked, tr)
            record_state(s, x, tr)
        for j in range(n_a):
            step_truth(a, b, l_w, x[j], u[j], wz[j, s], x_new)
            for c in range(6):
                x[j, c] = x_new[c]
        for m in range(m_ue):
            for i in range(z_ue.shape[1]):
                z_ue[m, i] = uz[m, s, i]
        ue_errors(ue, x, z_ue, err)
        count_errors(tally, err)
        if tr.on:
            position_errors(x, pos)
            record_errors(s, err, pos, tr)


@dataclass(frozen=True)
class Member:
    """One run of :func:`run_many`: a scenario under one scheme (None: the scenario's),
    `count_at` as in :func:`run`, an optional prebuilt world."""

    scenario: Scenario
    scheme: str | None = None
    count_at: tuple[float, ...] = ()
    world: World | None = None


def stream_layout(w: World) -> tuple[int, int, int, int]:
    """What the run's streams are (:meth:`RunStreams.for_world`): UAV_A, UAV_B, UEs, serving."""
    return w.n_uav, w.n_beacon, w.n_ue, int(w.serving.shape[1])


class _Flight:
    """One member's own state in a run: its world, faults, CC model and state, truth, UEs,
    true states and traces; it flies the slots it is given the draws of."""

    def __init__(self, m: Member, seed: int, traces: bool) -> None:
        sc = m.scenario
        refused = batch_refusal(sc.events)
        if refused is not None:
            raise ConfigError(f"{sc.name}: {refused}")
        self.count_at = tuple(m.count_at)
        self.w = m.world or World.build(sc)
        self.faults = SensingFaults(self.w, seed)
        self.core = CcCore(self.w, m.scheme, scenario=sc, count_at=self.count_at)
        self.truth = Truth.build(self.w, self.core.spec.controlled)
        self.ue = UeModel.build(self.w)
        self.x = np.zeros((self.w.n_uav, 6))
        self.traces: list[dict[str, np.ndarray]] | None = [] if traces else None

    def fly(self, done: int, n: int, draws: Draws, dummy) -> None:
        """Slots done .. done+n-1 on `draws` (the run's draws of those slots)."""
        keep, blocked = self.faults.keep(done, n), self.faults.blocked(done, n)
        tr = trace.allocate(n, self.w) if self.traces is not None else None
        core = self.core
        run_chunk(done, n, core.params, core.model, self.truth, self.ue, draws, keep, blocked,
                  self.x, core.state, core.last_plan, core.last_close, core.tally,
                  trace.record(tr) if tr is not None else dummy)
        if tr is not None:
            self.traces.append(tr)

    def result(self, n_total: int, seed: int) -> Result:
        core = self.core
        metrics = Metrics(core.metrics(n_total, seed))
        metrics_at = [Metrics(core.metrics(n_total, seed, at=k)) for k in range(len(self.count_at))]
        merged = None
        if self.traces is not None:
            merged = {k: np.concatenate([t[k] for t in self.traces]) for k in trace.ALL}
        return Result(metrics, merged, self.w, metrics_at)


def run_many(members: list[Member], slots: int, seed: int, traces: bool = False,
             chunk: int = 4096, progress: Callable[[int, int], None] | None = None) -> list[Result]:
    """Run every member for `slots` slots with run seed `seed` on one set of draws: the named
    streams depend only on the seed and the stream layout (:func:`stream_layout`), so members
    that share it (another scheme, lambda, P_req, MSE_req, discretisation) draw the same
    numbers, and each chunk of slots is drawn once and flown by every member in turn. Each
    result is exactly what :func:`run` of that member gives; the draws, a quarter of a paper
    run's time, are paid once. A member whose layout differs is a ValueError."""
    if slots < 1:
        raise ValueError(f"a run needs at least one slot (got {slots})")
    if not members:
        raise ValueError("run_many needs at least one member")
    flights = [_Flight(m, seed, traces) for m in members]
    layout = stream_layout(flights[0].w)
    for m, f in zip(members, flights):
        if stream_layout(f.w) != layout:
            raise ValueError(f"{m.scenario.name}: streams of (UAV_A, UAV_B, UEs, serving) "
                             f"{stream_layout(f.w)} cannot share the draws of {layout}")
    rs = RunStreams.for_world(flights[0].w, seed)
    bufs = rs.buffers(max(1, min(chunk, slots)))
    dummy = trace.record(trace.allocate(1, flights[0].w), on=False)
    done = 0
    while done < slots:
        n = min(chunk, slots - done)
        draws = Draws(*rs.fill(bufs, n))
        for f in flights:
            f.fly(done, n, draws, dummy)
        done += n
        if progress is not None:
            progress(done, slots)
    return [f.result(slots, seed) for f in flights]


def run(sc: Scenario, slots: int | None = None, seed: int | None = None,
        scheme: str | None = None, traces: bool = False, chunk: int = 4096,
        progress: Callable[[int, int], None] | None = None, world: World | None = None,
        count_at: tuple[float, ...] = ()) -> Result:
    """Run `sc` (with optional slot/seed/scheme overrides) and return its metrics (and traces).

    `count_at`: further MSE_req thresholds; ``metrics_at[k]`` is then the run's metrics with
    the service failures counted at count_at[k], what a run of the scenario at that MSE_req
    gives (allowed only for a scheme that never reads MSE_req, :mod:`scc.tally`)."""
    n_total = sc.slots if slots is None else int(slots)
    seed = sc.seed if seed is None else int(seed)
    return run_many([Member(sc, scheme, tuple(count_at), world)], n_total, seed, traces,
                    chunk, progress)[0]
