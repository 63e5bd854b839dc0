"""Experiments that share one run: the MSE_req sweep points of a scheme that never reads MSE_req.

A scheme whose decisions never read MSE_req (``SchemeSpec.reads_mse_req`` false: continuous,
periodic, none) flies the same trajectories, senses in the same slots and spends the same symbols
at any MSE_req; only its service failures (UE-slots whose E{MSE}, eq. 38, exceeds MSE_req) depend
on the threshold. The batch experiments that agree in everything but MSE_req (a sweep of Fig.
12a-14a, and its printed-B variant) are therefore one run counted at every member's threshold
(:mod:`scc.tally`): each member's metrics are exactly what its own run gives, and the runs that
are not made are about a fifth of the reproduction's slots. The members share their random
numbers (each point is still the rate over its 10^6 slots, and the curve is monotone in MSE_req
as the true one is); docs/performance.md, "Reproduction".

Experiments whose resolved scenarios are equal in everything, MSE_req included (the Fig. 12a point
at the paper's MSE_req and the Fig. 12b point at the paper's lambda and P_req), are the same
computation whatever the scheme reads: they share one run too, each taking its metrics.

Runs that are not the same computation still draw the same random numbers when they have the
same run seed, slots and stream layout (the named streams depend on nothing else): the chunks of
every sweep point with seed 2 draw what the others with seed 2 draw. Such units run in groups of
:data:`DRAW_GROUP` on one set of draws (:class:`DrawGroup`, :func:`scc.engine.run_many`), a
quarter of each run's compute paid once per group; each member's metrics are still exactly its
own run's.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from ..config import scenario_from_dict
from ..scheme_registry import spec
from ..world import World
from .experiments import Experiment
from .units import BATCH, DrawGroup, Unit

DRAW_GROUP = 6
"""Units per :class:`DrawGroup`: the draws paid once for six runs (about 0.79 of their time
one by one, bench/bench_shared_draws.py), in units of about ten seconds that two workers still
share out evenly at the end of a run."""


def family_key(exp: Experiment, config: dict) -> str | None:
    """What `exp` (`config`: its resolved scenario) shares a run with others on, or None when
    its run is its own (a SIL run, a run whose traces are kept): the resolved scenario, the
    scheme, slots and seeds, less MSE_req for a scheme that never reads it."""
    if exp.producer != BATCH or exp.series:
        return None
    scenario = json.loads(json.dumps(config))
    if not spec(exp.scheme).reads_mse_req:
        scenario["positioning"].pop("mse_req_m2")
    scenario.pop("seed", None)
    scenario.pop("slots", None)
    return json.dumps([scenario, exp.scheme, exp.slots, list(exp.seeds)], sort_keys=True)


def plan_units(experiments: list[Experiment], configs: dict[str, dict], configs_dir: Path,
               sil_root: Path | None = None) -> list[Unit]:
    """The units that run `experiments` (in their order; `configs`: name -> resolved scenario):
    each experiment's own units, except that a family of two or more members runs once, as the
    units of its first member (``Unit.serves`` naming the members in order), counting the
    failures at every member's MSE_req (``Unit.count_at``) when the scheme never reads it."""
    keys = {exp.name: family_key(exp, configs[exp.name]) for exp in experiments}
    families: dict[str, list[Experiment]] = {}
    for exp in experiments:
        if keys[exp.name] is not None:
            families.setdefault(keys[exp.name], []).append(exp)
    out: list[Unit] = []
    for exp in experiments:
        members = families.get(keys[exp.name] or "", [exp])
        if members[0] is not exp:
            continue                       # run by its family's first member
        units = exp.units(configs_dir, sil_root)
        if len(members) > 1:
            count_at = () if spec(exp.scheme).reads_mse_req else tuple(
                float(configs[m.name]["positioning"]["mse_req_m2"]) for m in members)
            units = [replace(u, count_at=count_at, serves=tuple(m.name for m in members))
                     for u in units]
        out += units
    return out


def _layout(config: dict) -> tuple[int, int, int, int]:
    """The stream layout of a resolved scenario: the engine's own :func:`scc.engine.stream_layout`
    of the world it builds (what run_many checks its members against)."""
    from ..engine import stream_layout
    return stream_layout(World.build(scenario_from_dict(config)))


def draw_key(unit: Unit, layouts: dict[str, tuple]) -> str | None:
    """What `unit` shares its draws on (seed, slots, stream layout), or None: a SIL run or a
    run whose traces are kept (short runs) runs alone. `layouts` caches the layout by the
    sections a world's counts come from (geometry: UAV_A, UAV_B, UEs; positioning: serving)."""
    if unit.producer != BATCH or unit.series:
        return None
    ckey = json.dumps([unit.config["geometry"], unit.config["positioning"]], sort_keys=True)
    if ckey not in layouts:
        layouts[ckey] = _layout(unit.config)
    return json.dumps([unit.seed, unit.slots, layouts[ckey]])


def group_units(units: list[Unit], size: int = DRAW_GROUP) -> list[Unit | DrawGroup]:
    """`units` with those that share their draws (:func:`draw_key`) gathered, in their order,
    into groups of up to `size`, each where its first member was; a group of one stays a unit."""
    layouts: dict[str, tuple] = {}
    open_group: dict[str, list[Unit]] = {}
    slots: list[Unit | list[Unit]] = []
    for u in units:
        key = draw_key(u, layouts)
        if key is None:
            slots.append(u)
            continue
        members = open_group.get(key)
        if members is None or len(members) == size:
            members = open_group[key] = []
            slots.append(members)
        members.append(u)
    return [x if isinstance(x, Unit) else (DrawGroup(tuple(x)) if len(x) > 1 else x[0])
            for x in slots]


def parts_of(unit: Unit | DrawGroup, out: dict) -> list[tuple[str, int, dict]]:
    """(experiment, chunk index, its part) for what `unit` returned: its own; one per member it
    serves, each with the metrics at that member's threshold (the run's own when all members
    share one); a group's, those of each member. Wall time is shared out equally."""
    if isinstance(unit, DrawGroup):
        share = out.get("wall_s", 0.0) / len(unit.members)
        return [part for member, o in zip(unit.members, out["members"])
                for part in parts_of(member, {**o, "wall_s": share})]
    if not unit.serves:
        return [(unit.experiment, unit.index, out)]
    share = out.get("wall_s", 0.0) / len(unit.serves)
    common = {k: v for k, v in out.items() if k != "metrics_at"}
    return [(name, unit.index,
             {**common, "metrics": out["metrics_at"][k] if unit.count_at else out["metrics"],
              "wall_s": share,
              "shared_run": {"run": unit.experiment, "experiments": list(unit.serves)}})
            for k, name in enumerate(unit.serves)]
