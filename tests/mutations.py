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
    Mutation("tls-no-name-check", "the clients accept any certificate of the run's CA, for any host",
             "scc/bus/tls.py", '"verify_name_on_connect": True}}', '"verify_name_on_connect": False}}',
             "tests/test_tls.py::test_the_clients_refuse_a_certificate_of_their_ca_for_another_name"),
    Mutation("tls-client-falls-back", "a TLS client may link over plain tcp/ when told a tcp/ locator",
             "scc/bus/tls.py", 'return {"protocols": [TLS], "tls": {"root_ca_certificate"',
             'return {"tls": {"root_ca_certificate"',
             "tests/test_tls.py::test_who_does_not_trust_the_ca_speaks_tcp_or_lacks_the_password_cannot_join"),
    Mutation("tls-auto-plain-beyond-loopback", "auto lets the router listen in plain text beyond loopback",
             "scc/bus/tls.py", 'if mode != "off" and beyond_loopback(listen):', "if False:",
             "tests/test_tls.py::test_a_locator_that_contradicts_sil_tls_is_refused_in_one_line"),
    Mutation("tls-host-names-are-loopback", "a host name counts as loopback (no TLS for tcp/HOST)",
             "scc/bus/tls.py", "    except ValueError:\n        return True", "    except ValueError:\n        return False",
             "tests/test_tls.py::test_a_locator_that_contradicts_sil_tls_is_refused_in_one_line"),
    Mutation("tls-key-readable", "the router's private key is written with the umask's mode",
             "scc/bus/tls.py", 'pem.private_key.decode("ascii"), private=True)',
             'pem.private_key.decode("ascii"), private=False)',
             "tests/test_tls.py::test_a_router_beyond_loopback_gets_tls_and_a_certificate_naming_its_host"),
    Mutation("tls-extra-names-dropped", "the certificate holds the listen host only, not sil.tls.names",
             "scc/bus/tls.py", "dict.fromkeys([host_of(connect), *extra])",
             "dict.fromkeys([host_of(connect)])",
             "tests/test_tls.py::test_a_router_beyond_loopback_gets_tls_and_a_certificate_naming_its_host"),
    Mutation("tls-wildcard-unnamed", "a certificate for 0.0.0.0 names neither loopback nor the host",
             "scc/bus/tls.py", "if names[0] in _UNSPECIFIED else ()", "if False else ()",
             "tests/test_tls.py::test_a_wildcard_listen_is_named_as_local_processes_and_other_hosts_reach_it"),
    Mutation("tls-given-unchecked", "a given certificate is used without the client's check",
             "scc/bus/tls.py", "        check_server(pem, plan.names, where=",
             "        (lambda *a, **k: None)(pem, plan.names, where=",
             "tests/test_tls.py::test_given_certificates_are_used_and_checked_as_a_client_would"),
    Mutation("tls-keep-any-name", "kept certificates are reused whatever host they name",
             "scc/bus/tls.py", "check_server(files.read(), names, valid_for",
             "check_server(files.read(), (), valid_for",
             "tests/test_compose.py::test_the_secrets_service_writes_a_certificate_naming_the_router"),
    Mutation("tls-keep-expiring", "kept certificates are reused until the moment they run out",
             "scc/bus/tls.py", "valid_for=dt.timedelta(days=RENEW_DAYS)", "valid_for=dt.timedelta(0)",
             "tests/test_compose.py::test_the_secrets_service_writes_a_certificate_naming_the_router"),
    Mutation("secrets-keep-without-tls", "kept Zenoh configurations are reused though TLS is now on",
             "scc/sil/secrets.py", "_router_link(out.router()) == access.router_link(lease_ms, files)",
             "out.router().exists()",
             "tests/test_compose.py::test_the_secrets_service_writes_a_certificate_naming_the_router"),
    Mutation("tls-router-without-certificate", "the router's configuration gets no TLS section",
             "scc/bus/access.py", '"link": router_link(lease, tls)}', '"link": router_link(lease)}',
             "tests/test_tls.py"),
    Mutation("tls-launcher-drops-it", "the launcher writes the secrets without the TLS plan",
             "scc/sil/launch.py", "keep=opts.secrets is not None, tls_plan=plan)",
             "keep=opts.secrets is not None, tls_plan=None)", "tests/test_tls.py"),
    Mutation("tls-compose-plain", "docker-compose's router listens on plain tcp/",
             "scc/sil/graph.py", 'protocol = "tcp" if sc.sil.tls.mode == "off" else "tls"',
             'protocol = "tcp"', "tests/test_compose.py"),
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
