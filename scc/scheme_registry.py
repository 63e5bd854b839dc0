"""The scheme registry: each scheme's name, whether it controls, its own options with their
defaults and its look-ahead, without loading any scheme's compiled code.

The scenario's validation (:class:`scc.config.Scheme`) and the CLI read this; the kernels
(:mod:`scc.schemes.dispatch`) and the scheme parameters (:mod:`scc.schemes.params`) load the
scheme modules it names. A scheme's position in :data:`REGISTRY` is its code, what the
compiled dispatch branches on.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping


@dataclass(frozen=True)
class SchemeSpec:
    """What the registry knows of one scheme (its module is ``scc.schemes.<name>``)."""

    name: str
    controlled: bool            # False: the conventional system of Sec. V-A (no command, no B u)
    summary: str
    options: Mapping[str, float] = field(default_factory=dict)   # ``scheme.options`` and defaults
    lookahead: int = 0          # slots of open-loop look-ahead of the state it needs (Plan.ahead)
    reads_mse_req: bool = True  # False: its decisions never read MSE_req, so a run is the same
                                # at any MSE_req and only its failure count depends on it

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))


WINDOW_OPTIONS = {"defer_cost_ratio": 1.5, "early_cost_ratio": 0.8, "max_success_rate": 0.999}
"""The options of the schemes that sense inside the free window by price (``optimized`` and
``split``, docs/schemes.md); their kernels read them in this order."""

REGISTRY: tuple[SchemeSpec, ...] = (
    SchemeSpec("proposed", True, "the paper's co-design: sense when kappa_j >= 0 (eq. 50-52)"),
    SchemeSpec("continuous", True, "every UAV_A sensed in every slot (Sec. V-B)",
               reads_mse_req=False),
    SchemeSpec("periodic", True, "every UAV_A sensed every periodic_interval_slots (Sec. V-C)",
               reads_mse_req=False),
    SchemeSpec("none", False, "the conventional system: no sensing, no control (Sec. V-A)",
               reads_mse_req=False),
    SchemeSpec("optimized", True, "sense when the channels are cheap, before the QoS needs it",
               WINDOW_OPTIONS, lookahead=3),
    SchemeSpec("split", True, "optimized, each sensing's target split over its three links "
               "with the fewest symbols (eq. 52 solved exactly)", WINDOW_OPTIONS, lookahead=3),
)


def names() -> tuple[str, ...]:
    """The registered schemes' names, in code order."""
    return tuple(s.name for s in REGISTRY)


def spec(name: str) -> SchemeSpec:
    """The registry entry of scheme `name` (a ValueError naming the registered ones if none)."""
    for s in REGISTRY:
        if s.name == name:
            return s
    raise ValueError(f"unknown scheme {name!r}; registered: {', '.join(names())}")


def code(name: str) -> int:
    """The scheme's index in the registry (what the compiled dispatch branches on)."""
    return REGISTRY.index(spec(name))
