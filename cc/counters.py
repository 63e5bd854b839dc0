"""What only the SIL service counts (the model's counters are CcCore's tally)."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SilCounters:
    """Rejected inputs by reason, the CC's compute time per slot and, in real time, when the
    reports were in and u was ready (ms after the slot's start) and the deadline misses."""

    rejected: dict = field(default_factory=dict)
    compute_ms: list = field(default_factory=list)
    reports_ms: list = field(default_factory=list)   # real time: slot start -> all reports in
    u_ready_ms: list = field(default_factory=list)   # real time: slot start -> its u sent
    deadline_misses: int = 0

    def count(self, reason: str, n: int = 1) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + n
