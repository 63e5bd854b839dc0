"""The pieces of work of a reproduction: a :class:`Unit` (one batch run or chunk, or one
lockstep SIL run, of a resolved scenario) and a :class:`DrawGroup` (batch units run on one set of
draws), with the rough cost of each that the progress line's ETA adds up."""
from __future__ import annotations

from dataclasses import dataclass, field

BATCH = "batch engine"
SIL = "SIL (lockstep)"


@dataclass(frozen=True)
class Unit:
    """One piece of work: a batch run (or chunk) or a lockstep SIL run of a resolved scenario."""

    experiment: str
    index: int
    config: dict = field(repr=False)   # resolved scenario (scenario_to_dict), slots/seed set
    scheme: str
    slots: int
    seed: int
    series: bool                        # keep per-slot traces (short runs only)
    producer: str = BATCH
    config_path: str = ""               # SIL only: the scenario file it came from
    sil_out: str = ""                   # SIL only: where the SIL writes logs, traces, tlog
    count_at: tuple[float, ...] = ()    # a shared run: the MSE_req of each experiment it serves
    serves: tuple[str, ...] = ()        # ... and those experiments, in order (.sharing)


@dataclass(frozen=True)
class DrawGroup:
    """Batch units that draw the same random numbers (one run seed, slots and stream layout:
    :func:`scc.engine.stream_layout`), run in one worker on one set of draws
    (:func:`scc.engine.run_many`, :mod:`.sharing`); each member's output is exactly what its
    own unit gives."""

    members: tuple[Unit, ...]
    producer: str = BATCH

    @property
    def experiment(self) -> str:
        return self.members[0].experiment

    @property
    def index(self) -> int:
        return self.members[0].index

    @property
    def serves(self) -> tuple[str, ...]:
        """Every experiment the group's members produce (a shared member serves several)."""
        return tuple(n for u in self.members for n in (u.serves or (u.experiment,)))


def unit_cost_s(unit: Unit | DrawGroup) -> float:
    """A rough cost in seconds, for the ETA (SIL: ~20 s per 120 slots on 2 cores; a group:
    its members' sum, less the draws they share)."""
    if isinstance(unit, DrawGroup):
        return 0.8 * sum(unit_cost_s(u) for u in unit.members)
    if unit.producer == SIL:
        return 0.15 * unit.slots
    rate = 55_000.0 if unit.scheme == "continuous" else 90_000.0
    return 0.05 + unit.slots / rate
