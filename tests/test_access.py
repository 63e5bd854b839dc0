"""Zenoh authentication and access control of a secured SIL run, on a real router process.

The router runs with the configuration `scc sil` generates (users dictionary and ACL); each
client joins with the credentials of one role. Every forgery an attacker on the Zenoh network
tried before (forged setpoints, reports, CSI, clock ticks, fault commands, final metrics)
must now be refused at the router, while the legitimate flows still pass."""
from __future__ import annotations

import queue
import signal
import subprocess
import sys
import time

import pytest

from scc.bus import access
from scc.sil import secrets
from scc.sil.graph import process_graph
from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint, wait_for_router
from tests.conftest import ROOT
from tests.test_transport import ENV, free_port

K = Keys()


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    """A router with the ACL of an 8-UAV graph (vehicles 1-4 in one process, 5-8 in another)."""
    d = tmp_path_factory.mktemp("acl")
    locator = f"tcp/127.0.0.1:{free_port()}"
    services = process_graph("c.yaml", list(range(1, 9)), 1, locator, str(d), False, None,
                             vehicles_per_process=4, endpoints=[])
    run = secrets.write(d / "secrets", services, K, list(range(1, 9)), (locator,),
                        access.lease_ms(20.0), signing=False)
    router = subprocess.Popen([sys.executable, "-m", "link_emulator.router", "--listen", locator,
                               "--config", str(run.router())], cwd=ROOT, env=ENV,
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stderr.readline()
        wait_for_router(ZenohEndpoint((locator,), config_file=str(run.zenoh(access.LAUNCHER))), 10)
        yield locator, run
    finally:
        router.send_signal(signal.SIGKILL)
        router.wait()


def join(secured, user: str) -> Bus:
    locator, run = secured
    return Bus.connect(ZenohEndpoint((locator,), config_file=str(run.zenoh(user))), timeout_s=5)


def received(q: queue.Queue, marker: str, timeout: float = 5.0) -> list[str]:
    """Keys received on ``q`` up to and including ``marker`` (FIFO from one sender)."""
    keys, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            key = q.get(timeout=0.1).key
        except queue.Empty:
            continue
        keys.append(key)
        if key == marker:
            return keys
    raise AssertionError(f"marker {marker} never arrived; got {keys}")


def test_no_credentials_or_wrong_password_cannot_join(secured, tmp_path):
    locator, run = secured
    with pytest.raises(ConnectionError):
        Bus.connect(ZenohEndpoint((locator,)), timeout_s=1.5)
    wrong = tmp_path / "wrong.json5"
    wrong.write_text('{"transport": {"auth": {"usrpwd": {"user": "cc", "password": "guess"}}}}')
    with pytest.raises(ConnectionError):
        Bus.connect(ZenohEndpoint((locator,), config_file=str(wrong)), timeout_s=1.5)


# (who forges, the key it puts on, what the forgery would have done)
FORGERIES = [
    ("uav-1-4", K.cc_tx(), "setpoint to another vehicle, as if from the CC"),
    ("uav-1-4", K.uav_tx(5), "telemetry of a vehicle it does not host"),
    ("uav-1-4", K.uav_sense(6), "a sensing report of another UAV_A"),
    ("uav-1-4", K.cc_rx(), "a frame past the radio, straight to the CC"),
    ("uav-1-4", K.link_csi(), "channel state (a NaN gain or a short list)"),
    ("uav-1-4", K.clock_air(), "a clock tick"),
    ("uav-1-4", K.link_control(), "a fault command"),
    ("uav-1-4", K.eval_summary(), "the final metrics"),
    ("evaluator", K.truth(3), "a vehicle's truth"),
    ("evaluator", K.clock(), "the CC's clock"),
    ("cc", K.uav_rx(1), "a frame to a vehicle past the radio (and its loss model)"),
    ("cc", K.link_control(), "a fault command without the operator's credential"),
    ("link-emulator", K.eval_errors(), "the UEs' errors"),
]


@pytest.mark.parametrize("user,key,what", FORGERIES, ids=[f"{u}->{k}" for u, k, _ in FORGERIES])
def test_forgery_is_refused_at_the_router(secured, user, key, what):
    with join(secured, access.OPERATOR) as watcher, join(secured, user) as forger:
        seen = watcher.subscribe_queue(f"{K.prefix}/**")
        marker = access.role_of(user, K, (1, 2, 3, 4) if user == "uav-1-4" else ()).puts[0].replace("*", "0")
        time.sleep(0.3)                                   # the subscription reaches the router
        forger.put(key, b"forged")
        forger.put(marker, b"marker")                     # legit, after it: FIFO from one session
        keys = received(seen, marker)
    assert key not in keys, f"{user} could put on {key}: {what}"


def test_legitimate_flows_pass_and_receivers_only_get_their_keys(secured):
    with join(secured, "uav-1-4") as uav, join(secured, "link-emulator") as link, \
            join(secured, "cc") as cc, join(secured, access.OPERATOR) as op:
        at_link = link.subscribe_queue(K.uav_tx_all())
        controls = link.subscribe_queue(K.link_control())   # another session: no order to it
        at_cc = cc.subscribe_queue(K.cc_rx())
        spy = cc.subscribe_queue(K.truth_all())               # not in the CC's role
        time.sleep(0.3)
        uav.put(K.truth(2), b"truth")                         # for the evaluator only
        uav.put(K.uav_tx(2), b"telemetry")
        op.put(K.link_control(), b'{"clear": true}')
        link.put(K.cc_rx(), b"to the cc")
        assert received(at_link, K.uav_tx(2)) == [K.uav_tx(2)]
        assert received(controls, K.link_control()) == [K.link_control()]
        assert received(at_cc, K.cc_rx()) == [K.cc_rx()]
        time.sleep(0.5)
        assert spy.empty(), "the CC received a vehicle's truth"
