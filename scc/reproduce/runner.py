"""`scc reproduce`: run the experiments of Sec. V over a pool, keep each result as it finishes,
then draw the figures and write ``report.md``.

Batch units go to the pool (embedded processes, or a Dask cluster with ``--cluster``); SIL units
(Fig. 11) go at the same time to a local one-process lane (the SIL starts its own processes on
this machine). ``--resume`` skips the experiments whose result JSON is present with the same
spec. Workers are spawned, so a script calling :func:`run` must guard its entry point with
``if __name__ == "__main__":`` (the ``scc`` console script does).
"""
from __future__ import annotations

import concurrent.futures as cf
import fnmatch
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .chunks import combine
from .executors import Executor, LocalPool, make_pool
from .experiments import Budget, Experiment, plan, scenario_seeds
from .progress import Lane, Progress
from .sharing import group_units, parts_of, plan_units
from .signals import sigterm_as_interrupt
from .store import Store, atomic_write_text
from .units import BATCH, SIL, DrawGroup, Unit, unit_cost_s
from .workers import run_unit

DEFAULT_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@dataclass(frozen=True)
class RunOptions:
    """What `scc reproduce` was asked to do (plus knobs for tests and partial runs)."""

    out: Path
    quick: bool = False
    workers: int | None = None
    cluster: str | None = None
    resume: bool = False
    only: tuple[str, ...] = ()          # shell patterns over experiment names; () = all
    configs_dir: Path = DEFAULT_CONFIGS
    budget: Budget | None = None        # None: Budget.for_mode(quick)
    outputs: bool = True                # draw figures and write report.md

    @classmethod
    def from_args(cls, args) -> "RunOptions":
        return cls(out=Path(getattr(args, "out", None) or "reproduction"),
                   quick=bool(getattr(args, "quick", False)),
                   workers=getattr(args, "workers", None),
                   cluster=getattr(args, "cluster", None),
                   resume=bool(getattr(args, "resume", False)),
                   budget=Budget.reduced(args.sweep_slots)
                   if getattr(args, "sweep_slots", None) else None)

    def resolved_budget(self) -> Budget:
        return self.budget or Budget.for_mode(self.quick)


@dataclass
class RunSummary:
    """What happened in one invocation."""

    planned: list[str]
    skipped: list[str] = field(default_factory=list)
    finished: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0


def select(experiments: list[Experiment], patterns: tuple[str, ...]) -> list[Experiment]:
    if not patterns:
        return experiments
    return [e for e in experiments if any(fnmatch.fnmatch(e.name, p) for p in patterns)]


def summary_line(metrics: dict) -> str:
    return (f"{metrics['scheme']}, {metrics['slots']} slots: sched "
            f"{metrics['scheduling_rate']:.4f}/s, symbols {metrics['symbols_rate']:.1f}/s, "
            f"failure {metrics['service_failure_rate']:.3e}")


def result_record(exp: Experiment, parts: list[dict], config: dict) -> dict:
    """The JSON written for a finished experiment (with its resolved scenario)."""
    rec = {"name": exp.name, "figure": exp.figure, "producer": exp.producer,
           "scenario": exp.scenario, "overrides": list(exp.overrides), "scheme": exp.scheme,
           "slots": exp.slots, "seeds": list(exp.seeds), "params": exp.params,
           "spec_hash": exp.spec_hash(),
           "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "config": config}
    rec.update(combine(exp, parts))
    return rec


class Scheduler:
    """Submits units, gathers their outputs per experiment, saves each finished experiment
    (a shared run's output is a part of each experiment it serves, :mod:`.sharing`)."""

    def __init__(self, experiments: list[Experiment], units: list[Unit | DrawGroup],
                 configs: dict[str, dict], store: Store, progress: Progress,
                 summary: RunSummary) -> None:
        self.experiments = {e.name: e for e in experiments}
        self.units = units
        self.configs = configs
        self.store = store
        self.progress = progress
        self.summary = summary
        self.parts: dict[str, list[dict | None]] = {e.name: [None] * len(e.seeds)
                                                    for e in experiments}
        self._batch_pool: Executor | None = None

    def submit_all(self, pool_factory: Callable[[], Executor]) -> tuple[dict, list[Executor]]:
        lanes: list[Executor] = []
        futures: dict[cf.Future, Unit | DrawGroup] = {}
        sil = [u for u in self.units if u.producer == SIL]
        batch = [u for u in self.units if u.producer == BATCH]
        if sil:
            lane = LocalPool(1)
            lanes.append(lane)
            futures.update({lane.submit(run_unit, u): u for u in sil})
        if batch:
            pool = pool_factory()
            lanes.append(pool)
            if BATCH in self.progress.lanes:
                self.progress.lanes[BATCH].workers = pool.workers
            futures.update({pool.submit(run_unit, u): u for u in batch})
            self._batch_pool = pool
        return futures, lanes

    def on_done(self, unit: Unit | DrawGroup, fut: cf.Future) -> list[Unit]:
        """Take a finished unit's output; returns the units to run again: the members of a
        group that failed, each alone, so that one member's failure is not its neighbours'."""
        try:
            out = fut.result()
        except Exception as err:               # noqa: BLE001 - reported, the others go on
            if isinstance(unit, DrawGroup):
                lane = self.progress.lanes[BATCH]
                lane.total_cost += sum(map(unit_cost_s, unit.members)) - unit_cost_s(unit)
                self.progress.note(f"a group of {len(unit.members)} units sharing their draws "
                                   f"failed ({type(err).__name__}: {err}); they run again alone")
                return list(unit.members)
            self.failed(unit, err)
            return []
        self.progress.advance(unit.producer, unit_cost_s(unit), out.get("wall_s"))
        for name, index, part in parts_of(unit, out):
            self.take(name, index, part)
        return []

    def failed(self, unit: Unit, err: BaseException) -> None:
        """`unit` failed with `err`: each experiment it serves is recorded as failed."""
        self.progress.advance(unit.producer, unit_cost_s(unit))
        for name in unit.serves or (unit.experiment,):
            self.summary.failed[name] = f"{type(err).__name__}: {err}"
        self.progress.note(f"FAILED {unit.experiment} (unit {unit.index}): "
                           f"{type(err).__name__}: {err}")

    def rerun(self, units: list[Unit], futures: dict) -> None:
        """Submit `units` again to the batch pool (a pool that cannot take them fails them)."""
        for u in units:
            try:
                futures[self._batch_pool.submit(run_unit, u)] = u
            except Exception as err:           # noqa: BLE001 - a broken pool: reported
                self.failed(u, err)

    def take(self, name: str, index: int, part: dict) -> None:
        """Chunk `index` of experiment `name`; the experiment is saved once it has every one."""
        if name in self.summary.failed:
            return
        self.parts[name][index] = part
        if all(p is not None for p in self.parts[name]):
            exp = self.experiments[name]
            rec = result_record(exp, self.parts[name], self.configs[name])
            self.store.save_result(rec)
            self.summary.finished.append(name)
            self.progress.experiment_done(name, summary_line(rec["metrics"]), rec["compute_s"])
            self.parts[name] = []

    def run(self, pool_factory: Callable[[], Executor]) -> None:
        futures, lanes = self.submit_all(pool_factory)
        try:
            while futures:
                done, _ = cf.wait(list(futures), return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    self.rerun(self.on_done(futures.pop(fut), fut), futures)
        except BaseException:
            for lane in lanes:
                lane.close(cancel=True)
            raise
        for lane in lanes:
            lane.close()


def prepare(opts: RunOptions) -> tuple[Store, list[Experiment]]:
    """The out directory and the experiments to consider (after --only)."""
    store = Store(Path(opts.out))
    store.make_dirs()
    experiments = select(plan(opts.resolved_budget(), scenario_seeds(opts.configs_dir)),
                         opts.only)
    return store, experiments


def run(opts: RunOptions, stream=None) -> RunSummary:
    """Run (or resume) the reproduction; returns what was skipped, finished and failed."""
    t0 = time.monotonic()
    stream = stream or sys.stderr
    store, experiments = prepare(opts)
    summary = RunSummary(planned=[e.name for e in experiments])
    todo, configs = [], {}
    for exp in experiments:
        configs[exp.name] = exp.resolved_config(opts.configs_dir)
        store.write_config(exp, configs[exp.name])
        if opts.resume and store.finished(exp):
            summary.skipped.append(exp.name)
        else:
            todo.append(exp)
    units = group_units(plan_units(todo, configs, opts.configs_dir, store.sil_dir.resolve()))
    progress = Progress(lanes=_lanes(opts, units), n_experiments=len(todo), stream=stream)
    if summary.skipped:
        progress.note(f"resume: {len(summary.skipped)} of {len(experiments)} experiments already "
                      f"finished in {store.results_dir}, skipped")
    where = f"Dask cluster {opts.cluster}" if opts.cluster else \
        f"{_pool_size(opts, units)} local worker(s)"
    progress.note(f"reproduce: {len(todo)} experiment(s), {len(units)} "
                  f"unit(s) on {where}; results in {store.results_dir}")
    try:
        Scheduler(todo, units, configs, store, progress, summary).run(
            lambda: make_pool(_pool_size(opts, units), opts.cluster))
    except KeyboardInterrupt:
        summary.wall_s = time.monotonic() - t0
        record_invocation(store, dict(invocation_record(opts, summary), interrupted=True))
        raise
    finally:
        progress.close()
    summary.wall_s = time.monotonic() - t0
    if opts.outputs:
        write_outputs(opts, store, experiments, summary)
    return summary


def _lanes(opts: RunOptions, units: list[Unit | DrawGroup]) -> dict[str, Lane]:
    """The pool lane and the SIL lane with their estimated costs (for the ETA)."""
    lanes = {BATCH: Lane(0.0, _pool_size(opts, units)), SIL: Lane(0.0, 1)}
    for u in units:
        lanes[u.producer].total_cost += unit_cost_s(u)
    return lanes


def _pool_size(opts: RunOptions, units: list[Unit | DrawGroup]) -> int:
    n_batch = sum(1 for u in units if u.producer == BATCH)
    return max(1, min(opts.workers or os.cpu_count() or 1, n_batch))


def invocation_record(opts: RunOptions, summary: RunSummary) -> dict:
    """What one call did (appended to run.json, so a resumed run keeps the earlier ones)."""
    return {"at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "quick": opts.quick,
            "budget": opts.resolved_budget().__dict__, "cluster": opts.cluster,
            "workers": opts.workers, "resume": opts.resume, "only": list(opts.only),
            "wall_s": round(summary.wall_s, 1), "finished": len(summary.finished),
            "skipped": len(summary.skipped), "failed": summary.failed}


def record_invocation(store: Store, rec: dict) -> list[dict]:
    """Append `rec` to run.json's history (a fresh, non-resumed run starts a new history)."""
    path = store.root / "run.json"
    history: list[dict] = []
    if rec["resume"] and path.exists():
        try:
            history = json.loads(path.read_text()).get("invocations", [])
        except json.JSONDecodeError:
            history = []
    history.append(rec)
    atomic_write_text(path, json.dumps({"invocations": history}, indent=2) + "\n")
    return history


def write_outputs(opts: RunOptions, store: Store, experiments: list[Experiment],
                  summary: RunSummary) -> None:
    """Figures and report.md from every result present (this run's and resumed ones)."""
    from .figures import draw_all
    from .report import write_report
    history = record_invocation(store, invocation_record(opts, summary))
    results = store.load_all(experiments)
    figures = draw_all(results, store.figures_dir)
    write_report(store.root / "report.md", results, experiments, figures, history)


def main(args) -> int:
    """`scc reproduce [--out DIR] [--quick] [--workers K] [--cluster ADDRESS] [--resume]`."""
    opts = RunOptions.from_args(args)
    with sigterm_as_interrupt():
        summary = run(opts)
    print(f"reproduce: {len(summary.finished)} finished, {len(summary.skipped)} resumed, "
          f"{len(summary.failed)} failed in {summary.wall_s:.1f} s; report: "
          f"{Path(opts.out) / 'report.md'}", file=sys.stderr)
    return 1 if summary.failed else 0
