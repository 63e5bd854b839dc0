"""Zenoh authentication and access control of a secured SIL run, on a real router process.

The router runs as the launcher starts it: the services come from the function ``scc sil``
builds its run with (:func:`scc.sil.launch.run_services`), the router with the configuration
(users dictionary and ACL) the launcher gives it, each client with the credentials the launcher
gives its process. A launcher that stopped applying authentication or the access rules fails
here. The fleet: 12 UAV_A, 1-10 simulated in two processes of 5, 11 an external autopilot
(bridge + ranging payload), 12 our own uav_sim on the SIL clock started by the user (bridge +
that vehicle's credentials): every role there is.

What each role may put and receive is written out below from the table of the roles (the
docstring of :mod:`scc.bus.access`, docs/sil.md "Security"), not taken from the rules the code
builds: a rule changed there (a vehicle hearing every vehicle's commands, a
bridge putting on the CC's keys) fails the matrix."""
from __future__ import annotations

import queue
import signal
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from scc.bus import access
from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint, wait_for_router
from scc.config import load_scenario
from scc.sil import launch
from tests.conftest import CONFIGS, ROOT
from tests.test_transport import ENV, free_port

K = Keys()
FLEET = range(1, 13)
SIMULATED = {"uav-1-5": range(1, 6), "uav-6-10": range(6, 11)}
PROBE = K.probe("matrix")


def _fleet_scenario(tmp: Path):
    hps = [[100.0 * i, 40.0 * (i % 3)] for i in FLEET]
    return load_scenario(CONFIGS / "paper.yaml", [
        f"geometry.hovering_points_m={hps}", "sil.vehicles_per_process=5",
        f"sil.vehicles=[{{uav: 11, mavlink: 'udpin:127.0.0.1:{free_port()}', clock: wall}}, "
        f"{{uav: 12, mavlink: 'udpout:127.0.0.1:{free_port()}', clock: sil}}]"])


def _each(make, uavs) -> set[str]:
    return {make(j) for j in uavs}


def _vehicle(uavs) -> tuple[set[str], set[str]]:
    """A vehicle process: its own vehicles' commands in, their telemetry, reports, truth and
    counters out."""
    return ({*_each(K.uav_tx, uavs), *_each(K.uav_sense, uavs), *_each(K.truth, uavs),
             *_each(K.uav_stats, uavs)}, {K.clock_air(), *_each(K.uav_rx, uavs)})


def every_key() -> set[str]:
    per_uav = (K.uav_tx, K.uav_rx, K.uav_sense, K.uav_stats, K.truth)
    return {*(make(j) for make in per_uav for j in FLEET), K.clock(), K.clock_air(), K.cc_tx(),
            K.cc_rx(), K.link_csi(), K.link_alloc(), K.link_slot_done(), K.link_control(),
            K.link_stats(), K.eval_errors(), K.eval_summary(), PROBE}


def expected_roles() -> dict[str, tuple[set[str], set[str]]]:
    """user -> (keys it may put, keys it may receive), as the table of the roles says."""
    roles = {
        "cc": ({K.clock(), K.cc_tx(), K.link_alloc()},
               {K.cc_rx(), K.link_csi(), K.link_slot_done(), K.link_stats(), K.eval_errors(),
                K.eval_summary(), *_each(K.uav_stats, FLEET)}),
        "link-emulator": ({K.clock_air(), *_each(K.uav_rx, FLEET), K.cc_rx(), K.link_csi(),
                           K.link_slot_done(), K.link_stats()},
                          {K.clock(), K.link_alloc(), K.link_control(), *_each(K.uav_tx, FLEET),
                           *_each(K.uav_sense, FLEET), K.cc_tx()}),
        "evaluator": ({K.eval_errors(), K.eval_summary()}, {K.clock_air(), *_each(K.truth, FLEET)}),
        "uav-12": _vehicle([12]),
        "bridge-11": ({K.uav_tx(11), K.truth(11)}, {K.clock_air(), K.uav_rx(11)}),
        "bridge-12": ({K.uav_tx(12), K.truth(12)}, {K.clock_air(), K.uav_rx(12)}),
        "payload-11": ({K.uav_tx(11), K.uav_sense(11), K.uav_stats(11)},
                       {K.clock_air(), K.uav_rx(11), K.truth(11)}),
        access.OPERATOR: ({K.link_control()}, every_key()),
        access.LAUNCHER: ({PROBE}, {PROBE, K.link_stats()}),
    }
    return roles | {name: _vehicle(uavs) for name, uavs in SIMULATED.items()}


def _option(argv: tuple[str, ...], flag: str, name: str) -> str:
    if flag not in argv:
        raise AssertionError(f"the launcher gave {name} no {flag}: {' '.join(argv)}")
    return argv[argv.index(flag) + 1]


def credentials_of(services, secrets: Path, locator: str, others=()) -> dict[str, str]:
    """Where each user's Zenoh configuration is: the launcher's --zenoh-config of its process,
    the secrets directory for ``others`` and the launcher's own user (no process of its)."""
    credentials = {s.name: _option(s.argv, "--zenoh-config", s.name) for s in services
                   if s.name != "router"}
    for user in (*others, access.OPERATOR, access.LAUNCHER):
        credentials[user] = launch.operator_endpoint(secrets, locator, user).config_file
    return credentials


@contextmanager
def launched_router(services, locator: str, credentials: dict[str, str]):
    """The router process started with the argv the launcher built, once it forwards samples
    (probed with the launcher's own credentials); killed on exit."""
    router = next(s for s in services if s.name == "router")
    proc = subprocess.Popen(router.argv, cwd=ROOT, env=ENV, stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in proc.stderr.readline()
        wait_for_router(ZenohEndpoint((locator,), config_file=credentials[access.LAUNCHER]), 10)
        yield proc
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    """The router of a 12-UAV run started with the argv the launcher builds; where each user's
    credentials are."""
    out = tmp_path_factory.mktemp("acl")
    locator = f"tcp/127.0.0.1:{free_port()}"
    services = launch.run_services("c.yaml", _fleet_scenario(out), launch.RunOptions(realtime=True),
                                   out, locator)
    credentials = credentials_of(services, out / "secrets", locator, ("uav-12",))
    with launched_router(services, locator, credentials):
        yield locator, credentials


def join(launched, user: str) -> Bus:
    locator, credentials = launched
    return Bus.connect(ZenohEndpoint((locator,), config_file=credentials[user]), timeout_s=5)


def test_no_credentials_or_wrong_password_cannot_join(launched, tmp_path):
    locator, _ = launched
    with pytest.raises(ConnectionError):
        Bus.connect(ZenohEndpoint((locator,)), timeout_s=1.5)
    wrong = tmp_path / "wrong.json5"
    wrong.write_text('{"transport": {"auth": {"usrpwd": {"user": "cc", "password": "guess"}}}}')
    with pytest.raises(ConnectionError):
        Bus.connect(ZenohEndpoint((locator,), config_file=str(wrong)), timeout_s=1.5)


def _drain(inboxes: dict[str, queue.SimpleQueue], got: set, want: set, timeout_s: float) -> None:
    """Take what arrived into ``got`` ((receiver, sender, key)) until it holds ``want`` or the
    time is up; then what more comes in a short grace."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not want <= got:
        time.sleep(0.05)
        _take(inboxes, got)
    time.sleep(0.3)
    _take(inboxes, got)


def _take(inboxes, got) -> None:
    for receiver, q in inboxes.items():
        while True:
            try:
                sample = q.get_nowait()
            except queue.Empty:
                break
            sender = sample.payload.decode()
            if sender != receiver:                   # a session hears its own puts locally
                got.add((receiver, sender, sample.key))


def test_every_role_puts_and_receives_only_its_keys(launched):
    """The access matrix: every user puts on every key of the run; every user subscribes to
    every key (and to the whole prefix). Exactly what the table allows arrives, and all of it."""
    roles, keys = expected_roles(), sorted(every_key())
    assert set(roles) == set(launched[1]), "a role of the launcher's graph is not in the table"
    buses = {user: join(launched, user) for user in roles}
    try:
        inboxes = {user: queue.SimpleQueue() for user in roles}
        for user, bus in buses.items():
            for key in [*keys, f"{K.prefix}/**"]:
                bus.subscribe_queue(key, inboxes[user])
        time.sleep(0.5)                              # the subscriptions reach the router
        for user, bus in buses.items():
            for key in keys:
                bus.put(key, user.encode())
        want = {(r, s, key) for s, (puts, _) in roles.items() for key in puts
                for r, (_, receives) in roles.items() if r != s and key in receives}
        got: set = set()
        _drain(inboxes, got, want, timeout_s=8.0)
    finally:
        for bus in buses.values():
            bus.close()
    forged = sorted({(s, key) for _, s, key in got - want if key not in roles[s][0]})
    leaked = sorted({(r, key) for r, _, key in got - want if key not in roles[r][1]})
    assert not forged, f"puts the router let through: {forged[:8]}"
    assert not leaked, f"samples a user received without the right: {leaked[:8]}"
    assert got == want, f"legitimate flows that did not arrive: {sorted(want - got)[:8]}"
