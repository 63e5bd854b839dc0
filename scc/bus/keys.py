"""Zenoh key expressions of the SIL graph (see docs/sil.md, "Zenoh keys").

Every process builds its keys from one :class:`Keys` value so that the prefix
(``sil.key_prefix`` in the configuration, ``scc`` by default) is applied
everywhere the same way. UAV_A indices ``j`` are 1-based, beacon link indices
``k`` are 0-based (0..2), exactly as on the wire.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

_cached = lru_cache(maxsize=16384, typed=True)
"""Per-frame keys are built and parsed thousands of times a second in a large fleet: memoised
(typed, so that ``True`` is never taken for ``1``; errors are not cached and raise each time)."""

UAV_KINDS: tuple[str, ...] = ("tx", "rx", "sense", "stats")
"""Kinds of per-vehicle keys below ``{prefix}/uav/{j}/``."""


def _check_index(name: str, value: int, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return value


@dataclass(frozen=True)
class Keys:
    """Key builder for one SIL run.

    Attributes:
        prefix: first chunk(s) of every key, without leading or trailing ``/``.
    """

    prefix: str = "scc"

    def __post_init__(self) -> None:
        p = self.prefix
        if not p or p.startswith("/") or p.endswith("/") or any(c in p for c in "*$?#"):
            raise ValueError(f"invalid key prefix {p!r}")

    # --- time --------------------------------------------------------------
    def clock(self) -> str:
        """CC -> link emulator slot tick."""
        return f"{self.prefix}/clock"

    def clock_air(self) -> str:
        """Link emulator -> vehicles/evaluator tick, re-published after the commands."""
        return f"{self.prefix}/clock/air"

    # --- vehicles ----------------------------------------------------------
    @_cached
    def uav_tx(self, j: int) -> str:
        """Vehicle ``j`` -> link emulator, command/telemetry MAVLink frames."""
        return f"{self.prefix}/uav/{_check_index('j', j, 1)}/tx"

    @_cached
    def uav_sense(self, j: int) -> str:
        """Vehicle ``j`` -> link emulator, its sensing report (the parts of its three beacon
        links in one message, :class:`scc.bus.protocol.ReportParts`)."""
        return f"{self.prefix}/uav/{_check_index('j', j, 1)}/sense"

    @_cached
    def uav_rx(self, j: int) -> str:
        """Link emulator -> vehicle ``j``, MAVLink frames from the CC."""
        return f"{self.prefix}/uav/{_check_index('j', j, 1)}/rx"

    def uav_tx_all(self) -> str:
        """Wildcard over :meth:`uav_tx` of every vehicle."""
        return f"{self.prefix}/uav/*/tx"

    def uav_stats(self, j: int) -> str:
        """Vehicle ``j`` -> CC, the autopilot's counters at the end of a run (JSON)."""
        return f"{self.prefix}/uav/{_check_index('j', j, 1)}/stats"

    def uav_stats_all(self) -> str:
        """Wildcard over :meth:`uav_stats`."""
        return f"{self.prefix}/uav/*/stats"

    def uav_sense_all(self) -> str:
        """Wildcard over :meth:`uav_sense` of every vehicle."""
        return f"{self.prefix}/uav/*/sense"

    # --- control centre ----------------------------------------------------
    def cc_tx(self) -> str:
        """CC -> link emulator, MAVLink frames for the vehicles: one
        :class:`scc.bus.protocol.LinkBundle` per message, an entry per vehicle link j."""
        return f"{self.prefix}/cc/tx"

    def cc_rx(self) -> str:
        """Link emulator -> CC, MAVLink frames that crossed the vehicles' links (telemetry and,
        from the beacon links, the sensing reports): :class:`scc.bus.protocol.LinkBundle`,
        the vehicle link j of each entry telling vehicles apart, never their system id."""
        return f"{self.prefix}/cc/rx"

    # --- link emulator -----------------------------------------------------
    def link_csi(self) -> str:
        """Link emulator -> CC, channel state per UAV_B (JSON)."""
        return f"{self.prefix}/link/csi"

    def link_alloc(self) -> str:
        """CC -> link emulator, blocklength allocation (JSON)."""
        return f"{self.prefix}/link/alloc"

    def link_slot_done(self) -> str:
        """Link emulator -> CC, all reports of a slot handled (JSON)."""
        return f"{self.prefix}/link/slot_done"

    def link_control(self) -> str:
        """Anyone -> link emulator, run-time fault command (JSON)."""
        return f"{self.prefix}/link/control"

    def link_stats(self) -> str:
        """Link emulator -> launcher, counters (JSON)."""
        return f"{self.prefix}/link/stats"

    # --- evaluation --------------------------------------------------------
    @_cached
    def truth(self, j: int) -> str:
        """Vehicle ``j`` -> evaluator, true state (8 float64 LE)."""
        return f"{self.prefix}/truth/{_check_index('j', j, 1)}"

    def truth_all(self) -> str:
        """Wildcard over :meth:`truth` of every vehicle."""
        return f"{self.prefix}/truth/*"

    def eval_errors(self) -> str:
        """Evaluator -> CC, the UEs' realised ILS errors after each slot (binary)."""
        return f"{self.prefix}/eval/errors"

    def eval_summary(self) -> str:
        """Evaluator -> CC, realised-error totals at the end of a run (JSON)."""
        return f"{self.prefix}/eval/summary"

    # --- infrastructure ----------------------------------------------------
    def probe(self, token: str) -> str:
        """Throw-away key used to check that a router forwards samples."""
        if not token or "/" in token or any(c in token for c in "*$?#"):
            raise ValueError(f"invalid probe token {token!r}")
        return f"{self.prefix}/_probe/{token}"

    # --- parsing -----------------------------------------------------------
    def _strip(self, key: str, middle: str) -> list[str]:
        head = f"{self.prefix}/{middle}/"
        if not key.startswith(head):
            raise ValueError(f"key {key!r} does not start with {head!r}")
        return key[len(head):].split("/")

    @staticmethod
    def _index(key: str, text: str, low: int) -> int:
        if not text.isdigit() or int(text) < low:
            raise ValueError(f"bad index {text!r} in key {key!r}")
        return int(text)

    @_cached
    def parse_uav_key(self, key: str) -> tuple[int, str]:
        """Split a vehicle key into ``(j, kind)``, ``kind`` one of :data:`UAV_KINDS`.

        Raises:
            ValueError: if ``key`` is not one of :meth:`uav_tx`, :meth:`uav_rx`,
                :meth:`uav_sense`, :meth:`uav_stats` under this prefix.
        """
        parts = self._strip(key, "uav")
        if len(parts) == 2 and parts[1] in UAV_KINDS:
            return self._index(key, parts[0], 1), parts[1]
        raise ValueError(f"key {key!r} is not a vehicle key (.../uav/j/tx|rx|sense|stats)")

    @_cached
    def parse_truth_key(self, key: str) -> int:
        """Vehicle index ``j`` of a :meth:`truth` key."""
        parts = self._strip(key, "truth")
        if len(parts) != 1:
            raise ValueError(f"key {key!r} is not a truth/j key")
        return self._index(key, parts[0], 1)
