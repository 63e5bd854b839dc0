"""Burst loss: the two-state Gilbert-Elliott channel, one state per slot.

The chain is in the good state G or the bad state B; from one slot to the next it goes G -> B
with probability p and B -> G with probability r, so that it is in B with the stationary
probability p / (p + r) and a stay in B lasts 1 / r slots on average (geometric); a frame crosses
with probability k in G and h in B, so the stationary loss probability is
(1 - k) r / (p + r) + (1 - h) p / (p + r) (Gilbert's model: k = 1, h = 0).

The states come from one uniform per slot of a named stream (:mod:`scc.streams`), whatever is
sent, so every process that asks for slot t gets the same state.
"""
from __future__ import annotations

import numpy as np


class GilbertElliott:
    """The states of one chain over slots 0, 1, ... of its window (slot 0 starts in G)."""

    def __init__(self, p: float, r: float, stream) -> None:
        if not (0 < p <= 1 and 0 < r <= 1):
            raise ValueError(f"Gilbert-Elliott: p = {p}, r = {r} must be in (0, 1]")
        self.p, self.r, self.stream = float(p), float(r), stream
        self._bad = np.zeros(0, dtype=np.bool_)

    def bad(self, i0: int, n: int) -> np.ndarray:
        """Is the chain in B in window slots i0 .. i0+n-1 (negative slots: G)?"""
        hi = i0 + n
        if hi > len(self._bad):
            self._extend(hi)
        out = np.zeros(n, dtype=np.bool_)
        lo = max(i0, 0)
        if hi > lo:
            out[lo - i0:] = self._bad[lo:hi]
        return out

    def _extend(self, upto: int) -> None:
        """States up to ``upto``: slot 0 is in G; slot i > 0 leaves slot i-1's state with the
        stream's i-th uniform (uniform 0 is drawn and unused: slot i always consumes uniform i)."""
        done = len(self._bad)
        u = self.stream.take(upto - done)[:, 0]
        states = np.empty(upto, dtype=np.bool_)
        states[:done] = self._bad
        bad = bool(self._bad[-1]) if done else False
        for i in range(done, upto):
            if i > 0:
                bad = (u[i - done] >= self.r) if bad else (u[i - done] < self.p)
            states[i] = bad
        self._bad = states
