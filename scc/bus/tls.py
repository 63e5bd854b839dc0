"""TLS of the SIL's Zenoh links: where it is on, the run's certificate files, and the sections of
the router's and the clients' Zenoh configurations that turn it on.

Zenoh's ``tls/HOST:PORT`` links (zenoh.io manual, "TLS authentication") carry the same protocol
as ``tcp/`` inside TLS 1.3 (rustls): the router presents a certificate, each client checks it
against the run's root CA and checks that it names the host the client connected to (Zenoh's
``verify_name_on_connect``, on). The clients still authenticate as Zenoh users (``usrpwd``,
:mod:`scc.bus.access`), now inside the encrypted channel; there is no client certificate
(mutual TLS would add a second credential per process for what the per-user passwords already
prove). Both sides also accept no link protocol but ``tls`` (``transport/link/protocols``): a
client told a ``tcp/`` locator by mistake fails to connect instead of sending in plain text,
and so does a router told to listen on one.

Policy (:func:`wanted`, ``sil.tls``): ``auto`` (the default) uses TLS wherever the router listens
on a ``tls/`` locator and refuses a plain-text locator beyond loopback; ``on`` requires
``tls/``; ``off`` requires plain text (the opt-out for a trusted network).
"""
from __future__ import annotations

import datetime as dt
import ipaddress
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from scc import atomic
from scc.bus.certificates import RENEW_DAYS, CertificateError, ServerPem, check_server, new_server

TLS = "tls"
ROOT_CA_NAME = "tls-root-ca.pem"
CERTIFICATE_NAME = "tls-router.pem"
PRIVATE_KEY_NAME = "tls-router.key"
_UNSPECIFIED = ("0.0.0.0", "::")


class TlsPolicyError(ValueError):
    """A router locator that contradicts ``sil.tls``; the message says what to give instead."""


def scheme(locator: str) -> str:
    """``tcp`` of ``tcp/127.0.0.1:7447``."""
    return locator.partition("/")[0]


def host_of(locator: str) -> str:
    """``127.0.0.1`` of ``tcp/127.0.0.1:7447`` (an IPv6 address without its brackets)."""
    address = locator.partition("/")[2].split("?")[0].split("#")[0]
    return address.rpartition(":")[0].strip("[]")


def beyond_loopback(locator: str) -> bool:
    """Can a listener on ``locator`` be reached from another host? Everything but a loopback
    address and ``localhost`` can (a host name may resolve to any interface)."""
    host = host_of(locator)
    if host == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:
        return True


def wanted(listen: str, mode: str) -> bool:
    """Does a router listening on ``listen`` use TLS under ``sil.tls: mode`` (auto, on, off)?

    Raises:
        TlsPolicyError: ``tls/`` with TLS off; a plain-text locator with TLS on, or beyond
            loopback unless TLS is off.
    """
    address = listen.partition("/")[2]
    if scheme(listen) == TLS:
        if mode == "off":
            raise TlsPolicyError(f"the router would listen on {listen} but TLS is off (sil.tls: "
                                 f"off, or --insecure, which writes no certificate): give "
                                 f"tcp/{address} or sil.tls: on")
        return True
    if mode == "on":
        raise TlsPolicyError(f"sil.tls is on but the router would listen on {listen}: give "
                             f"tls/{address}")
    if mode != "off" and beyond_loopback(listen):
        raise TlsPolicyError(f"the router would listen on {listen}, beyond loopback, in plain "
                             f"text: give tls/{address} (TLS, the default there) or sil.tls: off")
    return False


def names_for(connect: str, extra: Sequence[str] = ()) -> tuple[str, ...]:
    """The names the router's certificate must hold: the host the clients connect to and
    ``extra`` (``sil.tls.names``: how other hosts reach it)."""
    return tuple(dict.fromkeys([host_of(connect), *extra]))


def _generated_names(names: Sequence[str]) -> list[str]:
    """``names`` and, for a router on an unspecified address (it listens on every interface),
    what local clients and other hosts may also reach it by: loopback and the host name."""
    local = ("127.0.0.1", "localhost", socket.gethostname()) if names[0] in _UNSPECIFIED else ()
    return list(dict.fromkeys([*names, *local]))


@dataclass(frozen=True)
class GivenCertificate:
    """The router's certificate, its key and the root CA, given as files (``sil.tls``)."""

    certificate: Path
    private_key: Path
    root_ca: Path


@dataclass(frozen=True)
class TlsPlan:
    """What the router's certificate must name, and the given certificate (None: generate one)."""

    names: tuple[str, ...]
    given: GivenCertificate | None = None


@dataclass(frozen=True)
class TlsFiles:
    """The router's certificate, its private key (mode 0600) and the root CA in a run's secrets."""

    root_ca: Path
    certificate: Path
    private_key: Path

    @classmethod
    def in_dir(cls, directory: Path) -> TlsFiles:
        return cls(directory / ROOT_CA_NAME, directory / CERTIFICATE_NAME, directory / PRIVATE_KEY_NAME)

    def router_link(self) -> dict:
        """The router's ``transport/link`` entries: its certificate and key, TLS links only."""
        return {"protocols": [TLS], "tls": {"listen_certificate": str(self.certificate),
                                            "listen_private_key": str(self.private_key)}}

    def client_link(self) -> dict:
        """A client's ``transport/link`` entries: trust the run's CA, check the router's name,
        TLS links only."""
        return {"protocols": [TLS], "tls": {"root_ca_certificate": str(self.root_ca),
                                            "verify_name_on_connect": True}}

    def read(self) -> ServerPem:
        return ServerPem(self.certificate.read_bytes(), self.private_key.read_bytes(),
                         self.root_ca.read_bytes())

    def write(self, pem: ServerPem) -> None:
        atomic.write_text(self.root_ca, pem.root_ca.decode("ascii"))
        atomic.write_text(self.certificate, pem.certificate.decode("ascii"))
        atomic.write_text(self.private_key, pem.private_key.decode("ascii"), private=True)


def _read_given(given: GivenCertificate) -> ServerPem:
    parts = []
    for field, path in (("certificate", given.certificate), ("private_key", given.private_key),
                        ("root_ca", given.root_ca)):
        try:
            parts.append(path.read_bytes())
        except OSError as err:
            raise CertificateError(f"sil.tls.{field}: {path}: {err.strerror or err}") from None
    return ServerPem(*parts)


def _still_serves(files: TlsFiles, names: Sequence[str]) -> bool:
    try:
        check_server(files.read(), names, valid_for=dt.timedelta(days=RENEW_DAYS))
    except (OSError, CertificateError):
        return False
    return True


def prepare(directory: Path, plan: TlsPlan, keep: bool = False) -> TlsFiles:
    """The router's certificate files in ``directory``: the given ones (checked, copied), those
    there already (``keep``, if they still serve ``plan.names`` for a while), or a new CA and
    certificate.

    Raises:
        CertificateError: a given certificate that a client would refuse, in one line.
    """
    files = TlsFiles.in_dir(directory)
    if plan.given is not None:
        pem = _read_given(plan.given)
        g = plan.given
        check_server(pem, plan.names, where=(f"sil.tls.certificate {g.certificate}",
                                             f"sil.tls.private_key {g.private_key}",
                                             f"sil.tls.root_ca {g.root_ca}"))
    elif keep and _still_serves(files, plan.names):
        return files
    else:
        pem = new_server(_generated_names(plan.names))
    files.write(pem)
    return files
