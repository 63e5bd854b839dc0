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
