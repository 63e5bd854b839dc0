"""The out directory of a reproduction.

``results/<experiment>.json`` one file per finished experiment, written atomically (temporary
file + rename) as soon as it finishes, so an interrupted run keeps what it finished;
``configs/<experiment>.yaml`` the resolved scenario of every experiment; ``figures/*.png``;
``sil/<experiment>/`` the SIL's own output (traces, logs, .tlog); ``report.md``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import yaml

from .. import atomic
from .experiments import Experiment


def atomic_write_text(path: Path, text: str) -> None:
    """Write `text` to `path` (its directory made if needed) so that readers see either the old
    file or the whole new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, text)


@dataclass(frozen=True)
class Store:
    root: Path

    @property
    def results_dir(self) -> Path:
        return self.root / "results"

    @property
    def configs_dir(self) -> Path:
        return self.root / "configs"

    @property
    def figures_dir(self) -> Path:
        return self.root / "figures"

    @property
    def sil_dir(self) -> Path:
        return self.root / "sil"

    def make_dirs(self) -> None:
        for d in (self.results_dir, self.configs_dir, self.figures_dir, self.sil_dir):
            d.mkdir(parents=True, exist_ok=True)

    def result_path(self, name: str) -> Path:
        return self.results_dir / f"{name}.json"

    def save_result(self, result: dict) -> None:
        atomic_write_text(self.result_path(result["name"]), json.dumps(result) + "\n")

    def load_result(self, name: str) -> dict | None:
        path = self.result_path(name)
        try:
            return json.loads(path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def finished(self, exp: Experiment) -> bool:
        """A result for exactly this experiment (same spec: slots, seeds, overrides) exists."""
        res = self.load_result(exp.name)
        return res is not None and res.get("spec_hash") == exp.spec_hash()

    def load_all(self, experiments: list[Experiment]) -> dict[str, dict]:
        """The results present for `experiments` (matching spec only), by name."""
        out = {}
        for exp in experiments:
            res = self.load_result(exp.name)
            if res is not None and res.get("spec_hash") == exp.spec_hash():
                out[exp.name] = res
        return out

    def write_config(self, exp: Experiment, resolved: dict) -> Path:
        """configs/<name>.yaml: the resolved scenario, with the run's slots and seeds."""
        data = json.loads(json.dumps(resolved))
        data["slots"] = exp.slots
        header = (f"# {exp.name} ({exp.figure}); produced by the {exp.producer}; scheme "
                  f"{exp.scheme}; base scenario configs/{exp.scenario}.yaml"
                  + (f" with {', '.join(exp.overrides)}" if exp.overrides else "") + "\n")
        if len(exp.seeds) > 1:
            header += (f"# run as {len(exp.seeds)} independent chunks of {exp.chunk_slots} slots "
                       f"with seeds {', '.join(map(str, exp.seeds))} (counts summed)\n")
        path = self.configs_dir / f"{exp.name}.yaml"
        atomic_write_text(path, header + yaml.safe_dump(data, sort_keys=False))
        return path
