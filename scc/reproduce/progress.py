"""Terminal progress of a reproduction, on stderr.

On a terminal: one tqdm bar for the whole run (weighted by the units' estimated cost) and,
above it, one line per finished experiment with the overall ETA. Elsewhere (CI logs, pipes): no
bar, the same line per finished experiment.

The ETA knows that work runs in parallel lanes (the pool, the SIL thread). Per lane it is the
remaining estimated cost, times the ratio of measured to estimated time of the finished units
(units estimated under 0.5 s are left out of that ratio: their time is mostly start-up), over
the lane's workers; the overall ETA is the slowest lane's.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TextIO

from ..sil.progress import hms


@dataclass
class Lane:
    """Estimated cost (s of one worker) of the units of one lane, and how much is done."""

    total_cost: float
    workers: int = 1
    done_cost: float = 0.0
    measured_s: float = 0.0          # wall time of the finished units counted in the ratio
    measured_cost: float = 0.0       # their estimated cost

    def add(self, cost: float, wall_s: float | None) -> None:
        self.done_cost += cost
        if wall_s is not None and cost >= 0.5:
            self.measured_s += wall_s
            self.measured_cost += cost

    def eta_s(self) -> float:
        remaining = max(0.0, self.total_cost - self.done_cost)
        ratio = self.measured_s / self.measured_cost if self.measured_cost > 0 else 1.0
        return remaining * ratio / max(1, self.workers)


@dataclass
class Progress:
    """Tracks done/total cost per lane and finished experiments; writes lines to `stream`."""

    lanes: dict[str, Lane]
    n_experiments: int
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    bar_enabled: bool | None = None
    done_experiments: int = 0
    t0: float = field(default_factory=time.monotonic)
    _bar: object = None

    @property
    def total_cost(self) -> float:
        return sum(lane.total_cost for lane in self.lanes.values())

    def __post_init__(self) -> None:
        tty = getattr(self.stream, "isatty", lambda: False)()
        if self.bar_enabled is None:
            self.bar_enabled = bool(tty)
        if self.bar_enabled:
            from tqdm import tqdm
            self._bar = tqdm(total=round(self.total_cost, 1), desc="reproduce", unit="s(est)",
                             file=self.stream, dynamic_ncols=True,
                             bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} "
                                        "est. s [{elapsed}<{remaining}]")

    def eta_s(self) -> float:
        """Remaining time: the slowest lane's."""
        return max((lane.eta_s() for lane in self.lanes.values()), default=0.0)

    def _write(self, line: str) -> None:
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def note(self, line: str) -> None:
        """A free-form line (start, resume, failures)."""
        self._write(line)

    def advance(self, lane: str, cost: float, wall_s: float | None = None) -> None:
        """A unit (chunk) of `lane` finished (estimated `cost`, measured `wall_s`)."""
        self.lanes[lane].add(cost, wall_s)
        if self._bar is not None:
            self._bar.update(round(cost, 1))

    def experiment_done(self, name: str, summary: str, wall_s: float) -> None:
        """An experiment finished: one line with its summary and the overall ETA."""
        self.done_experiments += 1
        eta = self.eta_s()
        self._write(f"[{self.done_experiments}/{self.n_experiments}] {name}: {summary} "
                    f"({wall_s:.1f} s; elapsed {hms(time.monotonic() - self.t0)}, "
                    f"ETA {hms(eta)})")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
