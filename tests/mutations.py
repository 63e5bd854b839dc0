"""Mutations the suite catches: plausible bugs, each put into a copy of the code alone, and the
test that must fail on it (docs/reliability.md, "Mutations the suite catches").

    python -m tests.mutations --list
    python -m tests.mutations NAME [NAME ...]     # or --all; --baseline also runs the test unmutated

Each mutation replaces one exact snippet of one file (it must occur there once) in a copy of
the repository's files (tracked or new, not ignored), then runs its test on the copy: the
mutation is caught when pytest reports a failed test (exit code 1; an error collecting the test
is not a catch). The worktree is never touched. The copy compiles its kernels afresh into a
cache of its own (about a minute for a test that runs them): a cached caller would keep the old
code inlined.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    """``old`` -> ``new`` in ``path``; ``test`` (a pytest node id) must fail on it."""

    name: str
    what: str
    path: str
    old: str
    new: str
    test: str


MUTATIONS: tuple[Mutation, ...] = (
    Mutation("vehicle-hears-all", "a vehicle may subscribe to every vehicle's commands",
             "scc/bus/access.py", "(k.clock_air(), *(k.uav_rx(j) for j in ids))",
             "(k.clock_air(), f\"{p}/uav/*/rx\")",
             "tests/test_access.py::test_every_role_puts_and_receives_only_its_keys"),
    Mutation("bridge-puts-cc", "the bridge may put on the CC's keys",
             "scc/bus/access.py", "return Role(service, (k.uav_tx(j), k.truth(j)),",
             "return Role(service, (k.uav_tx(j), k.truth(j), k.cc_rx(), k.cc_tx()),",
             "tests/test_access.py::test_every_role_puts_and_receives_only_its_keys"),
    Mutation("launcher-no-router-config", "the launcher starts the router without its users and ACL",
             "scc/sil/secrets.py", 'extra = ["--config", str(at.router())]', "extra = []",
             "tests/test_access.py"),
    Mutation("launcher-insecure", "the launcher writes no secrets (authentication and rules off)",
             "scc/sil/launch.py", "    if not opts.insecure:\n        extra = external_sil_vehicles(sc)",
             "    if False:\n        extra = external_sil_vehicles(sc)",
             "tests/test_access.py"),
    Mutation("decoder-1e400", "1e400 passes a decoder as a finite value",
             "scc/bus/protocol.py",
             "not isinstance(value, (int, float)) or not math.isfinite(value):",
             "not isinstance(value, (int, float)):",
             "tests/test_fuzz.py::test_a_number_json_reads_as_infinite_is_refused"),
    Mutation("alloc-uav-0", "UAV_A index 0 is accepted in an allocation",
             "scc/bus/protocol.py", 'j = _int(item[0], where, "j", 1, n_uav)',
             'j = _int(item[0], where, "j", 0, n_uav)',
             "tests/test_fuzz.py::test_an_allocation_names_uav_a_1_to_n_and_links_0_to_2"),
    Mutation("slot-2-63", "a slot number up to 2^63 is accepted", "scc/bus/protocol.py",
             "MAX_SLOT = 2**40", "MAX_SLOT = 2**63",
             "tests/test_fuzz.py::test_slot_numbers_past_2_40_are_refused_everywhere"),
    Mutation("px4-failsafe-rows", "the PX4 failsafe-action rows 3 and 4 are swapped",
             "scc/flavours/px4.py", '3: "RTL", 4: "LAND"', '3: "LAND", 4: "RTL"',
             "tests/test_flavours.py::test_failsafe_action_rows"),
    Mutation("px4-failsafe-choice", "PX4's brake and hold actions are swapped",
             "scc/flavours/px4.py", 'failsafe_action_of={"brake": 5, "hold": 0}',
             'failsafe_action_of={"brake": 0, "hold": 5}',
             "tests/test_flavours.py::test_failsafe_configuration_per_flavour"),
    Mutation("identity-no-seed", "the resume checkpoint's identity omits the seed",
             "cc/service.py", '"scheme": sc.scheme.name, "seed": self.ctx.seed,',
             '"scheme": sc.scheme.name,',
             "tests/test_cc_recorder.py::test_the_ccs_run_identity_tells_every_other_run_apart"),
    Mutation("atomic-no-fsync", "the atomic writer skips fsync", "scc/atomic.py",
             "            os.fsync(f.fileno())\n", "",
             "tests/test_atomic.py::test_the_new_content_is_on_disk_before_it_replaces_the_old"),
    Mutation("tally-link-twice", "the tally counts one link's symbols twice", "scc/tally.py",
             "theta[j, 0] + theta[j, 1] + theta[j, 2]", "theta[j, 0] + theta[j, 1] + theta[j, 1]",
             "tests/test_trace.py::test_symbols_are_the_allocated_blocklengths_summed_independently"),
    Mutation("gcs-by-index", "GCS frames are routed by UAV index instead of system id",
             "cc/service.py", "if target_system in (0, view.sysid):", "if target_system in (0, j):",
             "tests/test_cc_links.py::test_a_ground_stations_frame_goes_to_the_vehicles_of_its_system_id"),
    Mutation("tlog-ms", "tlog timestamps are in ms instead of us", "cc/tlog.py",
             "int(time.time() * 1e6)", "int(time.time() * 1e3)",
             "tests/test_cc_links.py::test_tlog_records_are_big_endian_microseconds_then_one_frame"),
    Mutation("failure-rate-denominator", "the service failure rate is taken over N_A, not M",
             "scc/metrics.py", "(t.slots * len(fail))", "(t.slots * len(t.schedules))",
             "tests/test_trace.py::test_service_failure_rate_is_a_hand_count_over_ue_slots"),
)
BY_NAME = {m.name: m for m in MUTATIONS}


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT, capture_output=True, check=True)
    return [p for p in out.stdout.decode().split("\0") if p and (ROOT / p).is_file()]


def _copy(dest: Path) -> None:
    for rel in _tracked():
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, dest / rel)


def apply(m: Mutation, tree: Path) -> None:
    path = tree / m.path
    text = path.read_text()
    if text.count(m.old) != 1:
        raise SystemExit(f"mutation {m.name}: {m.path} holds {text.count(m.old)} copies of "
                         f"its snippet (the code moved: update tests/mutations.py)")
    path.write_text(text.replace(m.old, m.new))


def run(m: Mutation, mutate: bool = True, show: bool = False) -> int:
    """pytest's exit code for ``m.test`` on a copy of the code, mutated unless ``mutate`` is off."""
    with tempfile.TemporaryDirectory(prefix=f"mutant-{m.name}-") as tmp:
        tree = Path(tmp) / "tree"
        _copy(tree)
        if mutate:
            apply(m, tree)
        env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1",
               "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        return subprocess.run([sys.executable, "-m", "pytest", m.test, "-p", "no:cacheprovider",
                               "-q", "-x", "--durations=0", "-o", "addopts="],
                              cwd=tree, env=env, stdout=None if show else subprocess.DEVNULL).returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.mutations", description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutations to check (see --list)")
    ap.add_argument("--all", action="store_true")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--baseline", action="store_true", help="also run each test on the code as it is")
    ap.add_argument("--show", action="store_true", help="show pytest's output")
    args = ap.parse_args(argv)
    if args.list:
        for m in MUTATIONS:
            print(f"{m.name:26} {m.what}  ->  {m.test}")
        return 0
    unknown = [n for n in args.names if n not in BY_NAME]
    if unknown or not (args.names or args.all):
        ap.error(f"unknown mutation {unknown[0]!r} (see --list)" if unknown else "name a mutation or --all")
    missed = 0
    for m in MUTATIONS if args.all else [BY_NAME[n] for n in args.names]:
        if args.baseline and run(m, mutate=False) != 0:
            print(f"BROKEN  {m.name}: {m.test} fails on the code as it is")
            missed += 1
            continue
        rc = run(m, show=args.show)
        caught = rc == 1
        missed += not caught
        print(f"{'CAUGHT' if caught else 'MISSED'}  {m.name}: {m.what} (pytest exit {rc})", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
