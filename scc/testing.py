"""Scenario tests from a user's own pytest file::

    from scc.testing import check_scenario

    def test_command_outage(tmp_path):
        result = check_scenario("scenarios/command_outage.yaml", tmp_path)
        assert result.passed, result.report()
        assert result.metrics["sil"]["fleet"]["failsafes"] >= 1

:func:`check_scenario` runs one scenario file as ``scc check`` does (lockstep SIL by default)
and returns its :class:`Result`: the verdict of every expectation, metrics.json and the run
directory. ConfigError (a ValueError) says what is wrong with the file, in one line.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .check import Outcome, plan, run_all
from .expectations import Verdict


@dataclass(frozen=True)
class Result:
    """One scenario's run and its expectations."""

    passed: bool
    verdicts: list[Verdict]
    metrics: dict | None
    run_dir: Path
    error: str | None

    def report(self) -> str:
        """The lines ``scc check`` prints for it."""
        return "\n".join(([f"FAIL  {self.error}"] if self.error else []) + [v.line() for v in self.verdicts])


def check_scenario(path: str | Path, out: str | Path, overrides: list[str] | tuple[str, ...] = (),
                   realtime: bool = False) -> Result:
    """Run scenario file ``path`` into ``out``/<name> and judge its ``expect:`` block."""
    overrides = list(overrides)
    planned = plan([str(path)], overrides, Path(out), realtime)
    outcome: Outcome = run_all(planned, overrides, jobs=1, report=lambda o: None)[0]
    return Result(outcome.passed, outcome.verdicts, outcome.metrics, outcome.planned.out, outcome.error)
