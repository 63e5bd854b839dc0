"""The UEs' positioning service (eq. 16-23), evaluated on the vehicles' true positions.

It reads the truth keys (the CC never does), so it is the SIL's referee: after slot t every
UAV_A has moved to t+1, and each UE ranges to its serving UAV_A and runs ILS against the HPs.
"""
from __future__ import annotations

import numpy as np

from scc import streams
from scc.records import UeModel
from scc.slot import position_errors, ue_errors
from scc.world import World


class UeEvaluator:
    def __init__(self, world: World, seed: int) -> None:
        self.world = world
        self.model = UeModel.build(world)
        n_s = world.serving.shape[1]
        self.noise = [streams.ue_ranging(seed, m + 1, n_s) for m in range(world.n_ue)]
        self.truth: dict[int, dict[int, np.ndarray]] = {}
        self.errors: list[np.ndarray] = []
        self.next_slot = 1
        self.skipped = 0             # slots evaluated with a vehicle's later truth

    def add_truth(self, slot: int, uav: int, x: np.ndarray) -> None:
        if slot < self.next_slot:      # slot 0: nobody has moved yet
            return
        self.truth.setdefault(slot, {})[uav] = x

    def _truth_of(self, uav: int) -> np.ndarray | None:
        """UAV_A uav's truth at slot next_slot or, if it has none (its process was restarted
        and joined later), at the first later slot it has one."""
        for slot in sorted(s for s in self.truth if s >= self.next_slot):
            x = self.truth[slot].get(uav)
            if x is not None:
                return x
        return None

    def ready(self) -> bool:
        have = self.truth.get(self.next_slot, {})
        if len(have) == self.world.n_uav:
            return True
        later = any(s > self.next_slot for s in self.truth)
        return later and all(self._truth_of(j) is not None for j in range(1, self.world.n_uav + 1))

    def evaluate(self) -> tuple[np.ndarray, np.ndarray]:
        """Realised ILS errors of the UEs and true position errors of the UAV_A after slot
        `next_slot - 1` (truth of slot `next_slot`; a vehicle without truth for it, absent while
        its process restarted, at its next truth)."""
        w = self.world
        x = np.array([self._truth_of(j + 1) for j in range(w.n_uav)])
        self.skipped += int(len(self.truth.get(self.next_slot, {})) < w.n_uav)
        self.truth.pop(self.next_slot, None)
        z = np.array([s.next() for s in self.noise])
        err = np.empty(w.n_ue)
        ue_errors(self.model, x, z, err)
        pos = np.empty(w.n_uav)
        position_errors(x, pos)
        self.errors.append(err)
        self.next_slot += 1
        return err, pos

    def summary(self) -> dict:
        e = np.array(self.errors) if self.errors else np.zeros((0, self.world.n_ue))
        sum_err2 = 0.0
        for v in e.ravel():           # slot by slot, UE by UE: the batch engine's order
            sum_err2 += float(v) * float(v)
        return {"slots": len(self.errors),
                "max_position_error": float(e.max()) if e.size else 0.0,
                "sum_err2": sum_err2, "err_count": int(e.size)}
