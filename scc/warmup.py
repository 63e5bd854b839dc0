"""`python -m scc.warmup [CONFIG ...]`: compile every model kernel once, ahead of the first run.

The models are compiled by numba and cached on disk (keyed by a hash of the sources, see
:mod:`scc`). The set-up command (``make``) and the docker image build run this, so that a
newcomer's first ``scc sim`` or ``scc sil`` does not spend half a minute compiling, and the
SIL's dozen processes never compile at the same time. Building each scenario's World also fills
the disk cache of its discretised plant and LQR gain (:func:`scc.models.dynamics.discretised_plant`),
so the SIL processes never import python-control (and matplotlib with it). Default: every
scenario in configs/.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from .config import ConfigError, load_scenario

DEFAULT_CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def warm(config: Path) -> None:
    """Compile what a batch run, every SIL process of ``config`` and the causal limit call."""
    from . import engine
    from .node import warm_up
    from .records import CcModel
    from .schemes.limit import limits
    from .world import World

    sc = load_scenario(config)
    engine.run(sc, slots=2)
    world = World.build(sc)
    warm_up(world)
    limits(world, CcModel.build(world, True), sc.scheme.success_rate, sc.seed, samples=8)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    configs = [Path(a) for a in args] or sorted(DEFAULT_CONFIGS.glob("*.yaml"))
    t0 = time.monotonic()
    try:
        for config in configs:
            warm(config)
    except ConfigError as err:
        print(f"scc.warmup: error: {err}", file=sys.stderr)
        return 2
    print(f"scc.warmup: compiled for {len(configs)} scenario(s) in {time.monotonic() - t0:.1f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
