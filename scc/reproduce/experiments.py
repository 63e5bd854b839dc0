"""The experiments of the paper's Sec. V as data.

An :class:`Experiment` is what one result JSON holds (e.g. one point of the MSE_req sweep of
Fig. 12a–14a). It is made of one or more :class:`Unit` objects, the pieces of work a worker
runs: a batch-engine run, a chunk of a long run, or a lockstep SIL run. Long sweep runs are split
into chunks run with consecutive seeds (scenario seed + k): each chunk is an independent run that
starts at rest at the HPs, and the chunks' counts are summed (the metrics are rates).

:func:`plan` is pure (the experiments for a :class:`Budget`). What a worker does with a unit is
:mod:`.workers`; how the chunks' outputs make an experiment's result, :mod:`.chunks`.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

from ..config import load_scenario, scenario_to_dict
from .units import BATCH, SIL, Unit

SWEEP_RMSE_M = tuple(range(2, 13))                     # Fig. 12a-14a: MSE_req = 2^2 .. 12^2 m^2
SWEEP_SCHEMES = ("proposed", "periodic", "continuous")
SWEEP_LAMBDA = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)          # Fig. 12b-14b: scaling factor lambda
SWEEP_P_REQ = (0.70, 0.75, 0.80, 0.85, 0.90, 0.95)      # Fig. 12b-14b: success rate P_req^(c)

@dataclass(frozen=True)
class Budget:
    """How long the runs are: the paper uses 10^6 slots per sweep point (Sec. V-D)."""

    sweep_slots: int = 1_000_000
    chunk_slots: int = 250_000
    long_slots: int = 100_000          # Fig. 8 bars: the long run beside the 60-slot one
    spread_seeds: int = 20             # seeds of the time-series runs' spread

    @classmethod
    def for_mode(cls, quick: bool) -> "Budget":
        """Default budget, or the --quick one (10^4-slot sweeps and long runs)."""
        if quick:
            return cls(sweep_slots=10_000, chunk_slots=10_000, long_slots=10_000, spread_seeds=5)
        return cls()

    @classmethod
    def reduced(cls, sweep_slots: int) -> "Budget":
        """``--sweep-slots N``: N slots per sweep point and long run, one chunk each (the
        spread runs keep their 20 seeds)."""
        if sweep_slots < 1:
            raise ValueError(f"--sweep-slots must be >= 1 (got {sweep_slots})")
        return cls(sweep_slots=sweep_slots, chunk_slots=sweep_slots, long_slots=sweep_slots)


@dataclass(frozen=True)
class Experiment:
    """One entry of Sec. V: a scenario variant under one scheme, run as one or more units."""

    name: str
    figure: str
    scenario: str                       # config file stem: paper, low_success, link_blocking
    overrides: tuple[str, ...]
    scheme: str
    slots: int
    seeds: tuple[int, ...]              # one per unit (chunk)
    series: bool
    producer: str = BATCH
    params: dict = field(default_factory=dict)   # sweep coordinates, e.g. {"rmse_req_m": 4}

    @property
    def chunk_slots(self) -> int:
        return self.slots // len(self.seeds)

    def scenario_path(self, configs_dir: Path) -> Path:
        return Path(configs_dir) / f"{self.scenario}.yaml"

    def resolved_config(self, configs_dir: Path) -> dict:
        """The fully resolved scenario of this experiment (slots and first seed filled in)."""
        sc = load_scenario(self.scenario_path(configs_dir), list(self.overrides))
        data = scenario_to_dict(sc)
        data["scheme"]["name"] = self.scheme
        data["slots"] = self.chunk_slots
        data["seed"] = self.seeds[0]
        return data

    def units(self, configs_dir: Path, sil_root: Path | None = None) -> list[Unit]:
        base = self.resolved_config(configs_dir)
        out = []
        for k, seed in enumerate(self.seeds):
            cfg = json.loads(json.dumps(base))
            cfg["seed"] = seed
            sil_out = str(Path(sil_root) / self.name) if (sil_root and self.producer == SIL) else ""
            out.append(Unit(self.name, k, cfg, self.scheme, self.chunk_slots, seed, self.series,
                            self.producer, str(self.scenario_path(configs_dir)), sil_out))
        return out

    def spec(self) -> dict:
        """What identifies the computation (a resumed run reuses a result only if equal)."""
        return {"scenario": self.scenario, "overrides": list(self.overrides),
                "scheme": self.scheme, "slots": self.slots, "seeds": list(self.seeds),
                "series": self.series, "producer": self.producer}

    def spec_hash(self) -> str:
        return hashlib.sha256(json.dumps(self.spec(), sort_keys=True).encode()).hexdigest()[:16]


def mse_name(scheme: str, rmse_m: int) -> str:
    """Name of the Fig. 12a-14a point at MSE_req = rmse_m^2."""
    return f"fig12a_{scheme}_r{rmse_m:02d}"


def lp_name(lam: float, p_req: float) -> str:
    """Name of the Fig. 12b-14b point at [lambda, P_req^(c)]."""
    return f"fig12b_lam{round(lam * 100):03d}_p{round(p_req * 100):03d}"


def _chunk_seeds(base_seed: int, slots: int, chunk: int) -> tuple[int, ...]:
    if slots % chunk:
        raise ValueError(f"{slots} slots do not split into chunks of {chunk}")
    return tuple(base_seed + k for k in range(slots // chunk))


def time_series_experiments(seeds: Mapping[str, int]) -> list[Experiment]:
    """Fig. 5-7, 9-11: the short runs whose per-slot traces the figures show (scenario seeds)."""
    s, low, blk = (seeds["paper"],), (seeds["low_success"],), (seeds["link_blocking"],)
    ex = [
        Experiment("fig05_conventional", "Fig. 5", "paper", (), "none", 60, s, True),
        Experiment("fig06_proposed", "Fig. 6, 7b/d/f, 8 (60 s)", "paper", (), "proposed", 60, s,
                   True),
        Experiment("fig07_continuous", "Fig. 7a/c/e, 8 (60 s)", "paper", (), "continuous", 60, s,
                   True),
        Experiment("fig09_periodic", "Fig. 9a/c, 10a/c", "low_success", (), "periodic", 120, low,
                   True),
        Experiment("fig09_proposed", "Fig. 9b/d, 10b/d", "low_success", (), "proposed", 120, low,
                   True),
    ]
    for scheme in ("periodic", "proposed"):
        ex.append(Experiment(f"fig11_{scheme}_batch", "Fig. 11 (batch check)", "link_blocking",
                             (), scheme, 120, blk, True, BATCH))
        ex.append(Experiment(f"fig11_{scheme}_sil", "Fig. 11", "link_blocking", (), scheme, 120,
                             blk, True, SIL))
    return ex


def long_run_experiments(seed: int, b: Budget) -> list[Experiment]:
    """Fig. 8: resource bars of the continuous and proposed schemes over a long run."""
    return [Experiment(f"fig08_long_{scheme}", "Fig. 8 (long run)", "paper", (), scheme,
                       b.long_slots, (seed,), False) for scheme in ("proposed", "continuous")]


def mse_sweep_experiments(seed: int, b: Budget) -> list[Experiment]:
    """Fig. 12a, 13a, 14a: MSE_req from 2^2 to 12^2 m^2 under three schemes."""
    seeds = _chunk_seeds(seed, b.sweep_slots, b.chunk_slots)
    return [Experiment(mse_name(scheme, r), "Fig. 12a-14a", "paper",
                       (f"positioning.mse_req_m2={r * r}",), scheme, b.sweep_slots, seeds, False,
                       params={"rmse_req_m": r, "mse_req_m2": r * r})
            for scheme in SWEEP_SCHEMES for r in SWEEP_RMSE_M]


def lambda_p_experiments(seed: int, b: Budget) -> list[Experiment]:
    """Fig. 12b, 13b, 14b: lambda x P_req^(c) grid, proposed scheme."""
    seeds = _chunk_seeds(seed, b.sweep_slots, b.chunk_slots)
    return [Experiment(lp_name(lam, p), "Fig. 12b-14b", "paper",
                       (f"scheme.scaling_factor={lam}", f"scheme.success_rate={p}"),
                       "proposed", b.sweep_slots, seeds, False,
                       params={"lambda": lam, "p_req": p})
            for lam in SWEEP_LAMBDA for p in SWEEP_P_REQ]


# ------------------------------------------------------------- variants beside the default model

# Suffixes of the experiments rerun with another model choice (the headline table shows them
# side by side): eq. (59)/(65) as printed (MODEL_NOTES pitfall 1, in the plant and the LQR),
# and theta rounded up to whole symbols.
PRINTED_B = "__printedB"
INTEGER_THETA = "__intTheta"
VARIANT_OVERRIDES = {PRINTED_B: ("dynamics.discretisation=paper",),
                     INTEGER_THETA: ("radio.integer_blocklength=true",)}
SEEDS = "__seeds"              # the time-series runs again over Budget.spread_seeds seeds
TIME_SERIES_BATCH = ("fig05_conventional", "fig06_proposed", "fig07_continuous",
                     "fig09_periodic", "fig09_proposed", "fig11_periodic_batch",
                     "fig11_proposed_batch")
# What the headline rows read besides the time series (Fig. 8 long runs, Fig. 12a-14a at
# 2^2 and 12^2, the Fig. 12b corner and the Fig. 13b corners).
HEADLINE_POINTS = (("fig08_long_proposed", "fig08_long_continuous")
                   + tuple(mse_name(s, r) for s in SWEEP_SCHEMES for r in (2, 12))
                   + tuple(lp_name(lam, p) for lam in SWEEP_LAMBDA if lam <= 0.8 + 1e-9
                           for p in SWEEP_P_REQ if p >= 0.80 - 1e-9)
                   + (lp_name(1.0, 0.95), lp_name(0.5, 0.70)))
VARIANT_BASES = {PRINTED_B: TIME_SERIES_BATCH + HEADLINE_POINTS,
                 INTEGER_THETA: ("fig07_continuous", "fig08_long_proposed",
                                 "fig08_long_continuous", lp_name(1.0, 0.95),
                                 lp_name(0.5, 0.70))}
# The beyond-paper scheme on the runs whose proposed-scheme rows the report shows beside it:
# {proposed experiment: optimized experiment}.
OPTIMIZED_FOR = {"fig06_proposed": "fig06_optimized", "fig09_proposed": "fig09_optimized",
                 "fig11_proposed_batch": "fig11_optimized_batch",
                 "fig11_proposed_sil": "fig11_optimized_batch",
                 "fig08_long_proposed": "fig08_long_optimized",
                 **{mse_name("proposed", r): mse_name("optimized", r) for r in (2, 12)}}


def variant_experiments(base: list[Experiment]) -> list[Experiment]:
    """The experiments of VARIANT_BASES rerun with each variant's overrides."""
    by_name = {e.name: e for e in base}
    return [replace(by_name[n], name=n + suffix, figure=f"{by_name[n].figure} ({suffix[2:]})",
                    overrides=by_name[n].overrides + extra)
            for suffix, extra in VARIANT_OVERRIDES.items() for n in VARIANT_BASES[suffix]
            if n in by_name]


def seed_experiments(base: list[Experiment], n_seeds: int) -> list[Experiment]:
    """The single-realisation time-series runs (default and printed B) over n_seeds seeds
    (the scenario seed + k), one per unit, every unit's traces kept (``seed_series``)."""
    by_name = {e.name: e for e in base}
    names = [n + v for v in ("", PRINTED_B) for n in TIME_SERIES_BATCH if n + v in by_name]
    return [replace(by_name[n], name=n + SEEDS, figure=f"{by_name[n].figure} (spread)",
                    slots=by_name[n].slots * n_seeds,
                    seeds=tuple(by_name[n].seeds[0] + k for k in range(n_seeds)))
            for n in names]


def optimized_experiments(base: list[Experiment]) -> list[Experiment]:
    """The beyond-paper scheme on the proposed scheme's headline runs (OPTIMIZED_FOR)."""
    by_name = {e.name: e for e in base}
    out: dict[str, Experiment] = {}
    for prop, opt in OPTIMIZED_FOR.items():
        if prop in by_name and opt not in out and by_name[prop].producer == BATCH:
            out[opt] = replace(by_name[prop], name=opt, scheme="optimized",
                               figure=f"{by_name[prop].figure} (optimized)")
    return list(out.values())


SCENARIOS = ("paper", "low_success", "link_blocking")


def scenario_seeds(configs_dir: Path) -> dict[str, int]:
    """The seed each shipped scenario file declares (README: how it was chosen)."""
    return {name: load_scenario(Path(configs_dir) / f"{name}.yaml").seed for name in SCENARIOS}


def plan(budget: Budget, seeds: Mapping[str, int]) -> list[Experiment]:
    """Every experiment of Sec. V, short ones first. Sweeps and long runs use the paper
    scenario's seed (chunk k of a sweep point: that seed + k)."""
    s = seeds["paper"]
    base = (time_series_experiments(seeds) + long_run_experiments(s, budget)
            + mse_sweep_experiments(s, budget) + lambda_p_experiments(s, budget))
    variants = variant_experiments(base)
    return base + variants + seed_experiments(base + variants, budget.spread_seeds) + optimized_experiments(base)
