"""The UEs' positioning service (eq. 16-23), evaluated on the vehicles' true positions.

It reads the truth keys (the CC never does), so it is the SIL's referee: after slot t every
UAV_A has moved to t+1, and each UE ranges to its serving UAV_A and runs ILS against the HPs.
"""
from __future__ import annotations

import numpy as np

from scc import streams
from scc.records import UeModel
from scc.slot import ue_errors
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

    def add_truth(self, slot: int, uav: int, x: np.ndarray) -> None:
        if slot < self.next_slot:      # slot 0: nobody has moved yet
            return
        self.truth.setdefault(slot, {})[uav] = x

    def ready(self) -> bool:
        return len(self.truth.get(self.next_slot, {})) == self.world.n_uav

    def evaluate(self) -> np.ndarray:
        """Realised ILS errors after slot `next_slot - 1` (truth of slot `next_slot`)."""
        w = self.world
        states = self.truth.pop(self.next_slot)
        x = np.array([states[j + 1] for j in range(w.n_uav)])
        z = np.array([s.next() for s in self.noise])
        err = np.empty(w.n_ue)
        ue_errors(self.model, x, z, err)
        self.errors.append(err)
        self.next_slot += 1
        return err

    def summary(self) -> dict:
        e = np.array(self.errors) if self.errors else np.zeros((0, self.world.n_ue))
        sum_err2 = 0.0
        for v in e.ravel():           # slot by slot, UE by UE: the batch engine's order
            sum_err2 += float(v) * float(v)
        return {"slots": len(self.errors),
                "max_position_error": float(e.max()) if e.size else 0.0,
                "sum_err2": sum_err2, "err_count": int(e.size)}
