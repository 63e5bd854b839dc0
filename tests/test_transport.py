"""Transport tests through a real router, with a publisher in another OS process."""

from __future__ import annotations

import json
import os
import queue
import random
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import cast

import pytest

from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint, client_config, router_config, wait_for_router

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
N_MESSAGES = 200


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Router:
    """``python -m link_emulator.router`` in a subprocess."""

    def __init__(self, locator: str) -> None:
        self.locator = locator
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "link_emulator.router", "--listen", locator],
            cwd=REPO, env=ENV, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True)

    def ready_line(self, timeout_s: float = 10.0) -> str:
        """First stderr line (the router prints exactly one when it listens)."""
        assert self.proc.stderr is not None
        readable, _, _ = select.select([self.proc.stderr], [], [], timeout_s)
        assert readable, f"router printed nothing within {timeout_s} s"
        return self.proc.stderr.readline().rstrip("\n")

    def stop(self, sig: int = signal.SIGTERM) -> int:
        """Signal the router and return its exit code (kills it if it hangs)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stderr is not None:
            self.proc.stderr.close()
        return self.proc.returncode


@pytest.fixture
def router() -> Iterator[Router]:
    r = Router(f"tcp/127.0.0.1:{free_port()}")
    try:
        assert r.ready_line() == f"zenoh router listening on {r.locator}"
        wait_for_router(ZenohEndpoint((r.locator,)), timeout_s=5)
        yield r
    finally:
        r.stop(signal.SIGKILL)


PAYLOAD_SRC = """
def payload(i):
    \"\"\"Message i: its index, then pseudo-random bytes (0..3 kB, 70 kB for some, fragmented).\"\"\"
    rng = random.Random(i)
    size = 70_000 if i % 50 == 7 else rng.randrange(0, 3000)
    return i.to_bytes(4, "little") + rng.randbytes(size)
"""
# The same definition is used here and in the sending process.
_payload_ns: dict[str, object] = {"random": random}
exec(PAYLOAD_SRC, _payload_ns)
payload = cast(Callable[[int], bytes], _payload_ns["payload"])


SENDER = """
import random, sys, time
from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint

locator, n = sys.argv[1], int(sys.argv[2])
keys = Keys()
exec(sys.argv[3])  # defines payload(i)
with Bus.connect(ZenohEndpoint((locator,))) as bus:
    go = bus.subscribe_queue("test/go")
    deadline = time.monotonic() + 10
    while True:                      # handshake: the receiver's routes exist once it answers
        bus.put("test/hello", b"")
        try:
            go.get(timeout=0.05)
            break
        except Exception:
            if time.monotonic() > deadline:
                sys.exit("no answer from the receiver")
    for i in range(n):
        key = keys.clock_air() if i % 3 == 0 else keys.uav_rx(3)
        bus.put(key, payload(i))
    bus.put_json(keys.link_alloc(), {"slot": 7, "links": [[1, 2, 123.5]], "done": True})
    bus.put(keys.link_stats(), "text é")
    done = bus.subscribe_queue("test/bye")
    done.get(timeout=10)
"""


def drain(q: queue.Queue[tuple[str, bytes]], n: int, timeout_s: float = 10.0) -> list[tuple[str, bytes]]:
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n:
        sample = q.get(timeout=max(0.01, deadline - time.monotonic()))
        out.append((sample.key, sample.payload))
    return out


def test_messages_arrive_intact_and_in_order_across_keys(router: Router) -> None:
    keys = Keys()
    k_air, k_rx = keys.clock_air(), keys.uav_rx(3)
    with Bus.connect(ZenohEndpoint((router.locator,))) as bus:
        merged = bus.subscribe_queue(k_air)              # two subscribers, one queue
        bus.subscribe_queue(k_rx, merged)
        wildcard = bus.subscribe_queue(f"{keys.prefix}/**")  # one subscriber over everything
        per_key: dict[str, list[bytes]] = {k_air: [], k_rx: []}
        bus.subscribe(k_air, lambda k, p: per_key[k].append(p))
        bus.subscribe(k_rx, lambda k, p: per_key[k].append(p))
        hello = bus.subscribe_queue("test/hello")
        sender = subprocess.Popen(
            [sys.executable, "-c", SENDER, router.locator, str(N_MESSAGES), PAYLOAD_SRC],
            cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            hello.get(timeout=10)
            bus.put("test/go", b"")
            got = drain(merged, N_MESSAGES)
            everything = drain(wildcard, N_MESSAGES + 2)
            bus.put("test/bye", b"")
            out, _ = sender.communicate(timeout=10)
            assert sender.returncode == 0, out
        finally:
            if sender.poll() is None:
                sender.kill()
                sender.wait()

    expected = [(k_air if i % 3 == 0 else k_rx, payload(i)) for i in range(N_MESSAGES)]
    # Intact, and in global send order although they came on two keys via two subscribers.
    assert [int.from_bytes(p[:4], "little") for _, p in got] == list(range(N_MESSAGES))
    assert got == expected
    assert everything[:N_MESSAGES] == expected
    for key in (k_air, k_rx):
        assert per_key[key] == [p for k, p in expected if k == key]
    k_alloc, data_alloc = everything[N_MESSAGES]
    assert k_alloc == keys.link_alloc()
    assert json.loads(data_alloc) == {"slot": 7, "links": [[1, 2, 123.5]], "done": True}
    assert everything[N_MESSAGES + 1] == (keys.link_stats(), "text é".encode())


def test_wildcard_subscription_reports_concrete_keys(router: Router) -> None:
    keys = Keys("sil_test")
    ep = ZenohEndpoint((router.locator,))
    with Bus.connect(ep) as rx, Bus.connect(ep) as tx:
        q_sense = rx.subscribe_queue(keys.uav_sense_all())
        q_truth = rx.subscribe_queue(keys.truth_all())
        q_stats = rx.subscribe_queue(keys.uav_stats_all())
        wait_for_router(ep, timeout_s=5)  # let the declarations settle in the router
        deadline = time.monotonic() + 5
        while q_sense.empty() and time.monotonic() < deadline:  # wait until the route exists
            tx.put(keys.uav_sense(1), b"warm-up")
            time.sleep(0.05)
        while not q_sense.empty():
            q_sense.get()
        tx.put(keys.uav_sense(4), b"s")
        tx.put(keys.truth(8), bytes(64))
        tx.put(keys.uav_stats(5), b"{}")
        tx.put(keys.uav_sense(5), b"t", attachment=b"\x07" * 8)
        key, data, att = q_sense.get(timeout=5)
        assert keys.parse_uav_key(key) == (4, "sense") and data == b"s" and att is None
        key, data, att = q_sense.get(timeout=5)
        assert keys.parse_uav_key(key) == (5, "sense") and data == b"t" and att == b"\x07" * 8
        key, data, _ = q_truth.get(timeout=5)
        assert keys.parse_truth_key(key) == 8 and data == bytes(64)
        key, data, _ = q_stats.get(timeout=5)
        assert keys.parse_uav_key(key) == (5, "stats") and data == b"{}"
    assert rx.closed and tx.closed
    with pytest.raises(RuntimeError, match="closed"):
        tx.put(keys.clock(), b"")
    tx.close()  # idempotent


def test_callbacks_may_publish_under_load(router: Router) -> None:
    """A relay (like the link emulator) re-publishing from its callback must not stall the path."""
    ep = ZenohEndpoint((router.locator,))
    n = 20_000
    with Bus.connect(ep) as src, Bus.connect(ep) as relay, Bus.connect(ep) as dst:
        out = dst.subscribe_queue("relay/out")
        failures = 0

        def forward(key: str, data: bytes) -> None:
            nonlocal failures
            if data == b"boom":
                failures += 1
                raise ValueError("a bad frame must not stop the dispatcher")
            relay.put("relay/out", data)

        relay.subscribe("relay/in", forward)
        deadline = time.monotonic() + 5
        while out.empty() and time.monotonic() < deadline:  # wait until both routes exist
            src.put("relay/in", b"warm-up")
            time.sleep(0.05)
        while not out.empty():
            out.get()
        src.put("relay/in", b"boom")
        for i in range(n):
            src.put("relay/in", i.to_bytes(4, "little") + bytes(500))
        got = [int.from_bytes(p[:4], "little") for _, p in drain(out, n, timeout_s=10)]
    assert got == list(range(n))
    assert failures == 1


def test_wait_for_router_without_router_raises_clear_error() -> None:
    locator = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    with pytest.raises(ConnectionError) as info:
        wait_for_router(ZenohEndpoint((locator,)), timeout_s=0.5)
    assert time.monotonic() - t0 < 3
    assert str(info.value).startswith(f"no Zenoh router at {locator}: ")
    with pytest.raises(ConnectionError, match=f"no Zenoh router at {locator}: "):
        Bus.connect(ZenohEndpoint((locator,)), timeout_s=0)


def test_a_client_started_before_its_router_joins_it_soon_after_it_listens() -> None:
    """An operator or a tool may start before the run's router. Zenoh's own backoff tries at
    0, 1, 3 and 7 s: a router listening at about 1.5 s was joined only at 3 s (and one at 3.5 s
    only at 7 s), after a short lockstep run was over."""
    locator = f"tcp/127.0.0.1:{free_port()}"
    joined: list[float] = []

    def join() -> None:
        with Bus.connect(ZenohEndpoint((locator,)), timeout_s=20):
            joined.append(time.monotonic())
    client = threading.Thread(target=join, daemon=True)
    client.start()
    time.sleep(1.2)
    r = Router(locator)
    try:
        r.ready_line()
        listening = time.monotonic()
        client.join(timeout=20)
    finally:
        r.stop()
    assert joined, "the client never joined"
    assert joined[0] - listening < 1.0, f"joined {joined[0] - listening:.2f} s after the router listened"


def test_router_exits_cleanly_on_sigint_and_sigterm() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        r = Router(f"tcp/127.0.0.1:{free_port()}")
        try:
            assert r.ready_line().startswith("zenoh router listening on tcp/127.0.0.1:")
        finally:
            assert r.stop(sig) == 0


def test_router_port_in_use_fails(router: Router) -> None:
    proc = subprocess.run([sys.executable, "-m", "link_emulator.router", "--listen", router.locator],
                          cwd=REPO, env=ENV, capture_output=True, text=True, timeout=10)
    assert proc.returncode == 1
    assert proc.stderr.startswith(f"zenoh router: cannot listen on {router.locator}: ")


def test_configs_stay_on_loopback() -> None:
    c = client_config(ZenohEndpoint())
    assert c.get_json("mode") == '"client"'
    assert c.get_json("scouting/multicast/enabled") == "false"
    assert c.get_json("scouting/gossip/enabled") == "false"
    assert json.loads(c.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(c.get_json("listen/endpoints")) == []
    assert json.loads(c.get_json("connect/retry"))["period_max_ms"] <= 250   # see the test above
    r = router_config(("tcp/127.0.0.1:7447",))
    assert r.get_json("mode") == '"router"'
    assert r.get_json("scouting/multicast/enabled") == "false"
    assert json.loads(r.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]


def test_endpoint_parsing() -> None:
    ep = ZenohEndpoint.parse("tcp/router:7447, tcp/127.0.0.1:7448")
    assert ep == ZenohEndpoint(("tcp/router:7447", "tcp/127.0.0.1:7448"), "client")
    for bad in ("", "router:7447"):
        with pytest.raises(ValueError):
            ZenohEndpoint.parse(bad)
    with pytest.raises(TypeError):
        ZenohEndpoint("tcp/127.0.0.1:7447")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        ZenohEndpoint(mode="router")


def test_keys_match_docs() -> None:
    k = Keys()
    assert [k.clock(), k.clock_air(), k.uav_tx(1), k.uav_sense(2), k.uav_rx(3), k.cc_tx(), k.cc_rx(),
            k.link_csi(), k.link_alloc(), k.link_slot_done(), k.link_control(), k.link_stats(), k.truth(5),
            k.uav_stats(7), k.eval_errors(), k.eval_summary()] == [
        "scc/clock", "scc/clock/air", "scc/uav/1/tx", "scc/uav/2/sense", "scc/uav/3/rx", "scc/cc/tx",
        "scc/cc/rx", "scc/link/csi", "scc/link/alloc", "scc/link/slot_done", "scc/link/control",
        "scc/link/stats", "scc/truth/5", "scc/uav/7/stats", "scc/eval/errors", "scc/eval/summary"]
    assert [k.uav_tx_all(), k.uav_sense_all(), k.truth_all(), k.uav_stats_all()] == [
        "scc/uav/*/tx", "scc/uav/*/sense", "scc/truth/*", "scc/uav/*/stats"]
    assert Keys("run7/scc").uav_rx(2) == "run7/scc/uav/2/rx"
    assert k.parse_uav_key("scc/uav/12/tx") == (12, "tx")
    assert k.parse_uav_key("scc/uav/3/rx") == (3, "rx")
    assert k.parse_uav_key("scc/uav/3/sense") == (3, "sense")
    assert k.parse_uav_key("scc/uav/3/stats") == (3, "stats")
    for bad in ("scc/uav/0/tx", "scc/uav/x/tx", "scc/uav/3/sense/2", "scc/uav/3/foo", "other/uav/3/tx",
                "scc/uav/3/tx/1", "scc/uav/-1/sense"):
        with pytest.raises(ValueError):
            k.parse_uav_key(bad)
    with pytest.raises(ValueError):
        k.uav_tx(0)
    with pytest.raises(ValueError):
        Keys("scc/")
