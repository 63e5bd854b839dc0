"""TLS between the Zenoh router and every process, on real routers the launcher configures.

The routers run as ``scc sil`` starts them (:func:`scc.sil.launch.run_services`: the argv, the
router's configuration, each process's credentials and the CA it trusts). A relay of the test's
own, between a process and the router, records every byte each way: over the plain-TCP run a
payload and the user name are there to read (so the relay does see the traffic), over TLS
neither is. Who does not trust the run's CA, speaks plain ``tcp/``, or lacks the password does
not join; a certificate from the trusted CA for another host name is refused (the clients
check the name). What the certificates hold is checked with pyca/cryptography's own verifier,
not with :mod:`scc.bus.certificates`.
"""
from __future__ import annotations

import copy
import datetime as dt
import ipaddress
import json
import queue
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.verification import PolicyBuilder, Store

from scc.bus import certificates
from scc.bus.keys import Keys
from scc.bus.session import Bus, ZenohEndpoint, router_config
from scc.config import load_scenario
from scc.sil import launch
from tests.conftest import CONFIGS
from tests.test_access import credentials_of, launched_router
from tests.test_config_validation import run_cli
from tests.test_transport import free_port

K = Keys()
PAPER = CONFIGS / "paper.yaml"
MARKER = b"payload-in-the-clear-7f3a9c"
LISTENER = "link-emulator"          # the user whose link the relay records (a long, rare name)
REFUSED_S = 1.0


class Tap:
    """A TCP relay from a free loopback port to ``port`` that records the bytes of each way."""

    def __init__(self, port: int) -> None:
        self.to_router, self.from_router = bytearray(), bytearray()
        self._target = port
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._sockets: list[socket.socket] = []
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            router = socket.create_connection(("127.0.0.1", self._target))
            self._sockets += [client, router]
            for a, b, record in ((client, router, self.to_router), (router, client, self.from_router)):
                threading.Thread(target=self._pump, args=(a, b, record), daemon=True).start()

    @staticmethod
    def _pump(a: socket.socket, b: socket.socket, record: bytearray) -> None:
        while True:
            try:
                data = a.recv(65536)
                if not data:
                    return
                record.extend(data)
                b.sendall(data)
            except OSError:
                return

    def locator(self, like: str) -> str:
        return f"{like.partition('/')[0]}/127.0.0.1:{self.port}"

    def close(self) -> None:
        self._listener.close()
        for s in self._sockets:
            s.close()


def _port(locator: str) -> int:
    return int(locator.rpartition(":")[2])


def _connect_of(services, name: str) -> str:
    argv = next(s.argv for s in services if s.name == name)
    return argv[argv.index("--connect") + 1]


@contextmanager
def _launched(tmp_path_factory, name: str, overrides: list[str]):
    """A run's router as the launcher starts it; (services, locator, credentials, secrets)."""
    out = tmp_path_factory.mktemp(name)
    sc = load_scenario(PAPER, overrides)
    locator = launch.router_locator(sc, None)
    services = launch.run_services("c.yaml", sc, launch.RunOptions(realtime=True), out, locator)
    credentials = credentials_of(services, out / "secrets", locator)
    with launched_router(services, locator, credentials):
        yield services, locator, credentials, out / "secrets"


@pytest.fixture(scope="module")
def tls_run(tmp_path_factory):
    """``sil.tls: on``: the router on a free loopback tls/ port."""
    with _launched(tmp_path_factory, "tls", ["sil.tls=on"]) as run:
        yield run


@pytest.fixture(scope="module")
def plain_run(tmp_path_factory):
    """The default on loopback: plain TCP (the comparison that shows the relay sees plaintext)."""
    with _launched(tmp_path_factory, "plain", []) as run:
        yield run


def _config(path: str) -> dict:
    return json.loads(Path(path).read_text())


def _variant(tmp_path: Path, name: str, base: dict, change) -> str:
    cfg = copy.deepcopy(base)
    change(cfg)
    path = tmp_path / f"{name}.json5"
    path.write_text(json.dumps(cfg))
    return str(path)


def _through_tap(run) -> tuple[Tap, bool]:
    """The CC puts ``MARKER`` on its commands key; the link emulator, joined through a relay,
    receives it. The relay and whether the sample came."""
    services, locator, credentials, _ = run
    tap = Tap(_port(locator))
    via = tap.locator(_connect_of(services, LISTENER))
    listener = Bus.connect(ZenohEndpoint((via,), config_file=credentials[LISTENER]), timeout_s=5)
    cc = Bus.connect(ZenohEndpoint((_connect_of(services, "cc"),), config_file=credentials["cc"]),
                     timeout_s=5)
    try:
        inbox = listener.subscribe_queue(K.cc_tx())
        deadline, got = time.monotonic() + 5, False
        while not got and time.monotonic() < deadline:
            cc.put(K.cc_tx(), MARKER)
            try:
                got = inbox.get(timeout=0.2).payload == MARKER
            except queue.Empty:
                pass
    finally:
        listener.close()
        cc.close()
        tap.close()
    return tap, got


def test_over_tls_the_payload_crosses_and_neither_it_nor_the_user_is_on_the_wire(tls_run, plain_run):
    plain, plain_got = _through_tap(plain_run)
    assert plain_got, "the plain-TCP run did not carry the sample through the relay"
    seen = bytes(plain.to_router + plain.from_router)
    assert MARKER in seen and LISTENER.encode() in seen, "the relay does not see plain text"

    assert _connect_of(tls_run[0], LISTENER).startswith("tls/127.0.0.1:")
    tap, got = _through_tap(tls_run)
    assert got, "a process with the launcher's configuration did not get the sample over TLS"
    wire = bytes(tap.to_router + tap.from_router)
    assert len(tap.from_router) > len(MARKER) and wire[:1] == b"\x16", "not a TLS handshake"
    assert MARKER not in wire, "the payload crossed the wire in plain text"
    assert LISTENER.encode() not in wire, "the usrpwd user name crossed the wire in plain text"


def test_who_does_not_trust_the_ca_speaks_tcp_or_lacks_the_password_cannot_join(tls_run, plain_run, tmp_path):
    """Each against the TLS router unless said; all at once (each waits out its refusal)."""
    services, locator, credentials, _ = tls_run
    base = _config(credentials["cc"])
    link = base["transport"]["link"]
    other_ca = tmp_path / "other-ca.pem"
    other_ca.write_bytes(certificates.new_server(["127.0.0.1"]).root_ca)
    plain_base = _config(plain_run[2]["cc"])
    plain_locator = plain_run[1]

    def without_tls(cfg):
        cfg["transport"]["link"].pop("tls")
        cfg["transport"]["link"].pop("protocols")

    def plain_credentials_tls_link(protocols: bool):
        def change(cfg):
            cfg["transport"]["link"]["tls"] = link["tls"]
            if protocols:
                cfg["transport"]["link"]["protocols"] = link["protocols"]
        return change

    tls_port = locator.replace("tls/", "tcp/")
    cases = {   # name: (locator, configuration, joins?)
        "another CA": (locator, _variant(tmp_path, "ca", base, lambda c: c["transport"]["link"]["tls"]
                                         .update(root_ca_certificate=str(other_ca))), False),
        "no CA (the system's roots)": (locator, _variant(tmp_path, "noca", base, without_tls), False),
        "plain tcp/ to the TLS port": (tls_port, _variant(tmp_path, "tcp", base, without_tls), False),
        "a wrong password": (locator, _variant(tmp_path, "pw", base, lambda c: c["transport"]["auth"]
                                               ["usrpwd"].update(password="guess")), False),
        # a TLS process told a tcp/ locator by mistake: it does not fall back to plain text
        "TLS client to a plain router": (plain_locator, _variant(
            tmp_path, "fallback", plain_base, plain_credentials_tls_link(True)), False),
        "control: the same without the TLS-only protocols": (plain_locator, _variant(
            tmp_path, "control", plain_base, plain_credentials_tls_link(False)), True),
        "control: the launcher's own": (locator, credentials["cc"], True),
    }

    def joins(case) -> bool:
        where, config, _ = case
        try:
            Bus.connect(ZenohEndpoint((where,), config_file=config), timeout_s=REFUSED_S).close()
        except ConnectionError:
            return False
        return True

    with ThreadPoolExecutor(len(cases)) as pool:
        outcome = dict(zip(cases, pool.map(joins, cases.values())))
    assert outcome == {name: want for name, (_, _, want) in cases.items()}


def _router_with(tmp_path: Path, router_cfg: dict, pem: certificates.ServerPem, name: str):
    """An in-process router on a free loopback tls/ port with the launcher's router
    configuration but ``pem``'s certificate."""
    for label, data in (("cert", pem.certificate), ("key", pem.private_key)):
        (tmp_path / f"{name}.{label}").write_bytes(data)
    config = _variant(tmp_path, f"router-{name}", router_cfg, lambda c: c["transport"]["link"]["tls"]
                      .update(listen_certificate=str(tmp_path / f"{name}.cert"),
                              listen_private_key=str(tmp_path / f"{name}.key")))
    locator = f"tls/127.0.0.1:{free_port()}"
    return zenoh.open(router_config((locator,), config)), locator


def test_the_clients_refuse_a_certificate_of_their_ca_for_another_name(tls_run, tmp_path):
    """A router showing a certificate the trusted CA signed, but for another host, is refused
    by the launcher's client configuration (name verification on); the same CA's certificate
    for 127.0.0.1 is taken (the control)."""
    _, _, credentials, secrets = tls_run
    router_cfg = json.loads((secrets / "zenoh-router.json5").read_text())
    pems = {"elsewhere.example": certificates.new_server(["elsewhere.example"])}
    right = certificates.new_server(["127.0.0.1"])
    pems["127.0.0.1"] = certificates.ServerPem(right.certificate, right.private_key, right.root_ca)
    joined = {}
    for name, pem in pems.items():
        (tmp_path / f"{name}.ca").write_bytes(pem.root_ca)
        client = _variant(tmp_path, f"client-{name}", _config(credentials["cc"]),
                          lambda c, ca=str(tmp_path / f"{name}.ca"):
                          c["transport"]["link"]["tls"].update(root_ca_certificate=ca))
        router, locator = _router_with(tmp_path, router_cfg, pem, name)
        try:
            Bus.connect(ZenohEndpoint((locator,), config_file=client), timeout_s=REFUSED_S).close()
            joined[name] = True
        except ConnectionError:
            joined[name] = False
        finally:
            router.close()
    assert joined == {"elsewhere.example": False, "127.0.0.1": True}


# --- what the launcher writes (no router started: these listen beyond loopback) --------------

def _verifies(cert_pem: bytes, ca_pem: bytes, name: str) -> bool:
    """Does a client trusting ``ca_pem`` accept ``cert_pem`` for ``name`` (cryptography's own
    path validation)?"""
    leaf, *chain = x509.load_pem_x509_certificates(cert_pem)
    try:
        subject = x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        subject = x509.DNSName(name)
    verifier = PolicyBuilder().store(Store(x509.load_pem_x509_certificates(ca_pem))).build_server_verifier(subject)
    try:
        verifier.verify(leaf, chain)
    except x509.verification.VerificationError:
        return False
    return True


def _services(tmp_path: Path, overrides: list[str], router: str | None = None, **options):
    sc = load_scenario(PAPER, overrides)
    opts = launch.RunOptions(realtime=True, router=router, **options)
    return launch.run_services("c.yaml", sc, opts, tmp_path, launch.router_locator(sc, router))


def test_a_router_beyond_loopback_gets_tls_and_a_certificate_naming_its_host(tmp_path):
    services = _services(tmp_path, ["sil.router_listen=tls/192.0.2.10:7447",
                                    "sil.tls.names=[uav-gw.example, 198.51.100.7]"])
    secrets = tmp_path / "secrets"
    router = next(s for s in services if s.name == "router")
    assert router.argv[router.argv.index("--listen") + 1] == "tls/192.0.2.10:7447"
    link = json.loads((secrets / "zenoh-router.json5").read_text())["transport"]["link"]
    assert link["protocols"] == ["tls"]
    cert, key = Path(link["tls"]["listen_certificate"]), Path(link["tls"]["listen_private_key"])
    assert cert.parent == key.parent == secrets and (key.stat().st_mode & 0o777) == 0o600
    assert "usrpwd" in json.loads((secrets / "zenoh-router.json5").read_text())["transport"]["auth"]
    cas = set()
    for s in services:
        if s.name == "router":
            continue
        assert _connect_of(services, s.name) == "tls/192.0.2.10:7447", s.name
        client = _config(s.argv[s.argv.index("--zenoh-config") + 1])["transport"]["link"]
        assert client["protocols"] == ["tls"], s.name
        assert client["tls"].get("verify_name_on_connect", True) is True, s.name
        cas.add(client["tls"]["root_ca_certificate"])
    (ca,) = cas
    for name in ("192.0.2.10", "uav-gw.example", "198.51.100.7"):
        assert _verifies(cert.read_bytes(), Path(ca).read_bytes(), name), name
    assert not _verifies(cert.read_bytes(), Path(ca).read_bytes(), "192.0.2.11")
    assert not _verifies(cert.read_bytes(), certificates.new_server(["192.0.2.10"]).root_ca, "192.0.2.10")
    leaf = x509.load_pem_x509_certificate(cert.read_bytes())
    assert leaf.not_valid_after_utc - dt.datetime.now(dt.timezone.utc) < dt.timedelta(days=31)
    # the CA signed this one certificate and its key is gone: no other private key is kept
    keys = [p.name for p in secrets.iterdir() if b"PRIVATE KEY" in p.read_bytes()]
    assert keys == [key.name]


def test_a_wildcard_listen_is_named_as_local_processes_and_other_hosts_reach_it(tmp_path):
    _services(tmp_path, ["sil.router_listen=tls/0.0.0.0:7447"])
    secrets = tmp_path / "secrets"
    cert, ca = (secrets / "tls-router.pem").read_bytes(), (secrets / "tls-root-ca.pem").read_bytes()
    for name in ("0.0.0.0", "127.0.0.1", "localhost", socket.gethostname()):
        assert _verifies(cert, ca, name), name


def test_on_loopback_the_default_stays_plain_tcp(tmp_path):
    services = _services(tmp_path, [])
    assert _connect_of(services, "cc").startswith("tcp/127.0.0.1:")
    link = json.loads((tmp_path / "secrets" / "zenoh-router.json5").read_text())["transport"]["link"]
    assert "tls" not in link and "protocols" not in link


REFUSED = [   # (overrides, --router, text the one line holds)
    (["sil.router_listen=tcp/0.0.0.0:7447"], None, "beyond loopback, in plain text: give tls/0.0.0.0:7447"),
    (["sil.router_listen=tcp/192.0.2.10:7447"], None, "or sil.tls: off"),
    (["sil.router_listen=tcp/router.example:7447"], None, "beyond loopback"),
    ([], "tcp/10.1.2.3:7447", "beyond loopback"),
    (["sil.tls=on", "sil.router_listen=tcp/127.0.0.1:7447"], None, "sil.tls is on but the router would listen on tcp/"),
    (["sil.tls=off", "sil.router_listen=tls/127.0.0.1:7447"], None, "but TLS is off"),
    (["sil.tls={certificate: c.pem, private_key: k.pem, root_ca: ca.pem}",
      "sil.router_listen=tcp/127.0.0.1:7447"], None, "certificate is given but the router would listen on tcp/"),
]


@pytest.mark.parametrize(("overrides", "router", "expected"), REFUSED,
                         ids=[" ".join(o) or f"--router {r}" for o, r, _ in REFUSED])
def test_a_locator_that_contradicts_sil_tls_is_refused_in_one_line(tmp_path, overrides, router, expected):
    with pytest.raises(launch.SilError) as err:
        _services(tmp_path, overrides, router)
    assert err.value.exit_code == 2 and expected in str(err.value) and "\n" not in str(err.value)


def test_the_cli_refuses_plain_text_beyond_loopback_before_starting_anything(tmp_path):
    rc, _, err = run_cli("sil", str(PAPER), "--out", str(tmp_path / "x"),
                         "--set", "sil.router_listen=tcp/0.0.0.0:7447")
    assert rc == 2 and "beyond loopback" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "x").exists()


def test_the_opt_outs_send_plain_text_where_asked(tmp_path):
    services = _services(tmp_path / "off", ["sil.tls=off", "sil.router_listen=tcp/0.0.0.0:7447"])
    assert _connect_of(services, "cc") == "tcp/0.0.0.0:7447"
    link = json.loads((tmp_path / "off" / "secrets" / "zenoh-router.json5").read_text())["transport"]["link"]
    assert "tls" not in link
    insecure = _services(tmp_path / "insecure", [], "tcp/0.0.0.0:7447", insecure=True)
    assert _connect_of(insecure, "cc") == "tcp/0.0.0.0:7447"
    with pytest.raises(launch.SilError, match="TLS is off"):
        _services(tmp_path / "insecure-tls", [], "tls/127.0.0.1:7447", insecure=True)


def _given(tmp_path: Path, cert: bytes, key: bytes, ca: bytes) -> list[str]:
    for name, data in (("cert.pem", cert), ("key.pem", key), ("ca.pem", ca)):
        (tmp_path / name).write_bytes(data)
    return ["sil.tls={certificate: %s, private_key: %s, root_ca: %s}"
            % (tmp_path / "cert.pem", tmp_path / "key.pem", tmp_path / "ca.pem")]


def test_given_certificates_are_used_and_checked_as_a_client_would(tmp_path):
    good = certificates.new_server(["127.0.0.1"])
    other = certificates.new_server(["127.0.0.1"])
    elsewhere = certificates.new_server(["elsewhere.example"])
    services = _services(tmp_path / "good", _given(tmp_path, good.certificate, good.private_key,
                                                   good.root_ca))
    assert _connect_of(services, "cc").startswith("tls/127.0.0.1:")   # given: TLS by default
    secrets = tmp_path / "good" / "secrets"
    assert (secrets / "tls-router.pem").read_bytes() == good.certificate
    assert (secrets / "tls-root-ca.pem").read_bytes() == good.root_ca
    assert (secrets / "tls-router.key").stat().st_mode & 0o777 == 0o600
    bad = {
        "sil.tls.private_key": (good.certificate, other.private_key, good.root_ca, "not the key of"),
        "sil.tls.root_ca": (good.certificate, good.private_key, other.root_ca, "refuses it for '127.0.0.1'"),
        "the name": (elsewhere.certificate, elsewhere.private_key, elsewhere.root_ca, "refuses it for '127.0.0.1'"),
        "not PEM": (b"junk", good.private_key, good.root_ca, "no PEM certificate"),
    }
    for what, (cert, key, ca, expected) in bad.items():
        with pytest.raises(launch.SilError) as err:
            _services(tmp_path / "bad", _given(tmp_path, cert, key, ca))
        assert err.value.exit_code == 2 and expected in str(err.value) and "\n" not in str(err.value), what
    missing = _given(tmp_path, good.certificate, good.private_key, good.root_ca)
    (tmp_path / "ca.pem").unlink()
    with pytest.raises(launch.SilError, match=r"sil.tls.root_ca: .*ca.pem: No such file"):
        _services(tmp_path / "missing", missing)
