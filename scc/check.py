"""`scc check SCENARIO... [--junit FILE] [--out DIR] [--set k=v] [--realtime] [--jobs N]`

Runs every scenario file (lockstep SIL by default; a scenario with an event only real time can
honour, a ``command_latency``, runs in real time; each as its own ``scc sil`` process tree,
several side by side up to the cores available), then judges its ``expect:`` block
(:mod:`scc.expectations`) and prints one line per expectation, PASS or FAIL, the measured value
against its bound. Exit 0 when every expectation of every scenario holds, 1 when one fails (or a
run fails), 2 on bad input: one line naming the file and the field, before anything runs.

``--junit FILE`` writes JUnit XML, one testcase per scenario, for CI systems.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import ConfigError, Scenario, load_scenario
from .events import batch_refusal, lockstep_refusal
from .expectations import Verdict, evaluate

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
_ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Planned:
    """One scenario to run: its file, the validated scenario, where its run goes."""

    path: Path
    scenario: Scenario
    out: Path
    realtime: bool = False


@dataclass
class Outcome:
    """What one scenario's run gave and what its expectations say."""

    planned: Planned
    exit_code: int
    seconds: float
    verdicts: list[Verdict] = field(default_factory=list)
    error: str | None = None
    metrics: dict | None = None

    @property
    def passed(self) -> bool:
        return self.error is None and all(v.passed for v in self.verdicts)


def plan(paths: list[str], overrides: list[str], out: Path, realtime: bool) -> list[Planned]:
    """Every scenario loaded and checked before anything runs; ConfigError names what is wrong."""
    planned, names = [], set()
    for text in paths:
        path = Path(text)
        sc = load_scenario(path, overrides)
        if sc.expect is None:
            raise ConfigError(f"{path}: expect: a scenario to check needs expectations")
        if sc.expect.sil_equals_batch and batch_refusal(sc.events) is not None:
            raise ConfigError(f"{path}: expect.sil_equals_batch: {batch_refusal(sc.events)}")
        if sc.name in names:
            raise ConfigError(f"{path}: name: another scenario of this check is named {sc.name!r}")
        names.add(sc.name)
        needs_realtime = lockstep_refusal(sc.events) is not None    # e.g. a latency event
        planned.append(Planned(path.resolve(), sc, (out / sc.name).resolve(), realtime or needs_realtime))
    return planned


def _command(p: Planned, overrides: list[str]) -> list[str]:
    cmd = [sys.executable, "-m", "scc.cli", "sil", str(p.path), "--out", str(p.out), "--force", "--json"]
    for item in overrides:
        cmd += ["--set", item]
    return cmd + (["--realtime"] if p.realtime else [])


def _load_traces(run: Path) -> dict | None:
    try:
        with np.load(run / "traces.npz") as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError):
        return None


def judge(p: Planned, exit_code: int, seconds: float, stderr: str) -> Outcome:
    """The outcome of a finished run from what it left in its directory."""
    outcome = Outcome(p, exit_code, seconds)
    try:
        outcome.metrics = json.loads((p.out / "metrics.json").read_text())
    except (OSError, ValueError):
        outcome.metrics = None
    if outcome.metrics is None or exit_code not in (0, 3):    # 3: a vehicle lost, metrics written
        last = stderr.strip().splitlines()[-1] if stderr.strip() else "no message"
        outcome.error = f"the run failed (exit {exit_code}): {last}"
    if outcome.metrics is None:
        return outcome
    batch = None
    if p.scenario.expect.sil_equals_batch:
        from . import engine
        batch = engine.run(p.scenario, traces=True).traces
    outcome.verdicts = evaluate(p.scenario.expect, p.scenario, outcome.metrics,
                                _load_traces(p.out), batch)
    return outcome


class StatusLine:
    """One self-updating line on a terminal (nothing elsewhere): what runs, how far, how long."""

    def __init__(self, stream, total: int) -> None:
        self.stream, self.total = stream, total
        self.on = stream.isatty()
        self.started = time.monotonic()
        self.shown = 0.0

    def show(self, running: list[str], done: int) -> None:
        now = time.monotonic()
        if self.on and now - self.shown >= 1.0:
            self.shown = now
            self.stream.write(f"\r\033[K{done} of {self.total} done, {now - self.started:.0f} s; "
                              f"running {', '.join(running)}")
            self.stream.flush()

    def clear(self) -> None:
        if self.on:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.shown = 0.0


def run_all(planned: list[Planned], overrides: list[str], jobs: int, report=print,
            status: StatusLine | None = None) -> list[Outcome]:
    """Run the scenarios, ``jobs`` at a time; report each as it finishes."""
    waiting, running, done = list(planned), {}, []
    while waiting or running:
        while waiting and len(running) < jobs:
            p = waiting.pop(0)
            p.out.parent.mkdir(parents=True, exist_ok=True)
            err = open(p.out.parent / f"{p.scenario.name}.stderr", "w+")
            proc = subprocess.Popen(_command(p, overrides), cwd=_ROOT, stdout=subprocess.DEVNULL,
                                    stderr=err, stdin=subprocess.DEVNULL)
            running[proc] = (p, err, time.monotonic())
        for proc in [q for q in running if q.poll() is not None]:
            p, err, started = running.pop(proc)
            err.seek(0)
            outcome = judge(p, proc.returncode, time.monotonic() - started, err.read())
            err.close()
            done.append(outcome)
            if status is not None:
                status.clear()
            report(outcome)
        if status is not None and running:
            status.show([p.scenario.name for p, _, _ in running.values()], len(done))
        time.sleep(0.1)
    order = {p.scenario.name: i for i, p in enumerate(planned)}
    return sorted(done, key=lambda o: order[o.planned.scenario.name])


def print_outcome(o: Outcome, stream=sys.stdout) -> None:
    verdict = "PASS" if o.passed else "FAIL"
    mode = "real time" if o.planned.realtime else "lockstep"
    print(f"{verdict} {o.planned.scenario.name} ({o.planned.path}, {mode}, {o.seconds:.0f} s, {o.planned.out})",
          file=stream, flush=True)
    if o.error:
        print(f"  FAIL  {o.error}", file=stream, flush=True)
    for v in o.verdicts:
        print(f"  {v.line()}", file=stream, flush=True)


def junit(outcomes: list[Outcome], path: Path) -> None:
    """JUnit XML: one testsuite, one testcase per scenario, the failed expectations as its failure."""
    failures = sum(not o.passed for o in outcomes)
    suite = ET.Element("testsuite", name="scc check", tests=str(len(outcomes)),
                       failures=str(failures), errors="0",
                       time=f"{sum(o.seconds for o in outcomes):.3f}")
    for o in outcomes:
        case = ET.SubElement(suite, "testcase", classname="scc.check", name=o.planned.scenario.name,
                             file=str(o.planned.path), time=f"{o.seconds:.3f}")
        lines = [v.line() for v in o.verdicts]
        if not o.passed:
            bad = ([o.error] if o.error else []) + [v.line() for v in o.verdicts if not v.passed]
            ET.SubElement(case, "failure", message=bad[0]).text = "\n".join(bad)
        ET.SubElement(case, "system-out").text = "\n".join(lines)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(suite).write(path, encoding="utf-8", xml_declaration=True)


def main(args) -> int:
    out = Path(args.out)
    try:
        planned = plan(args.scenarios, args.set, out, args.realtime)
    except ConfigError as err:
        print(f"scc: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    jobs = args.jobs or max(1, min(len(planned), os.cpu_count() or 1))
    outcomes = run_all(planned, args.set, jobs, report=print_outcome,
                       status=StatusLine(sys.stderr, len(planned)))
    failed = [o for o in outcomes if not o.passed]
    if args.junit:
        junit(outcomes, Path(args.junit))
    print(f"{len(outcomes) - len(failed)} of {len(outcomes)} scenarios passed"
          + (f"; failed: {', '.join(o.planned.scenario.name for o in failed)}" if failed else ""))
    return EXIT_FAILED if failed else 0
