import pathlib

import pytest

from scc.config import load_scenario
from scc.world import World

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def paper():
    return load_scenario(CONFIGS / "paper.yaml")


@pytest.fixture(scope="session")
def paper_world(paper):
    return World.build(paper)


GROUPED = 4
"""Vehicles per OS process in the SIL tests that are not about one vehicle's process: each
process costs about 1.6 s of CPU to start, and the paper's eight one-vehicle processes made most
of a short run's time. (The default, one per process, is what test_sil.py's paper run and the
tests that kill or stop one vehicle's process use.)"""


def grouped_config(tmp_path: pathlib.Path, name: str = "paper", per_process: int = GROUPED,
                   sil: dict | None = None, **sections):
    """configs/<name>.yaml with ``sil.vehicles_per_process`` = ``per_process``: its path (for
    the launcher and the secrets) and its scenario. ``sil`` updates the sil section, every
    other keyword replaces a top-level one (``events=[...]``, ``slots=20``)."""
    import yaml

    from scc.config import scenario_from_dict, scenario_to_dict
    data = scenario_to_dict(load_scenario(CONFIGS / f"{name}.yaml"))
    data["sil"]["vehicles_per_process"] = per_process
    data["sil"].update(sil or {})
    data.update(sections)
    path = tmp_path / f"{name}-grouped.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, scenario_from_dict(data)
