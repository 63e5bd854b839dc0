"""X.509 certificates of the router's TLS: a run's own CA and router certificate, and the check
of certificates a user gives (``pyca/cryptography``).

The run's CA signs exactly one certificate, the router's, then its private key is dropped: it is
never written anywhere, so nobody can mint another certificate the run's clients would trust.
Keys are ECDSA P-256, signatures SHA-256 (TLS 1.3's mandatory-to-implement pair, RFC 8446
section 9.1). The router's certificate names, as subject alternative names (RFC 5280 section
4.2.1.6), every host name or address its clients reach it by: rustls, under Zenoh, refuses a
server whose certificate does not name the host it connected to.

:func:`check_server` verifies a server certificate as a client will (the chain up to the root
CA, the validity period, the names, RFC 5280 path validation as the Web PKI profile does it) and
that the private key is the certificate's, with one line saying what is wrong.
"""
from __future__ import annotations

import datetime as dt
import ipaddress
from collections.abc import Sequence
from dataclasses import dataclass

from cryptography import x509
from cryptography.exceptions import UnsupportedAlgorithm
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
from cryptography.x509.verification import PolicyBuilder, Store, VerificationError

VALID_DAYS = 30
"""How long a run's certificates are valid (a compose volume keeps them across runs and
renews them before they run out: :data:`RENEW_DAYS`)."""
RENEW_DAYS = 2
"""Kept certificates valid for less than this are made afresh."""
_BACKDATE = dt.timedelta(hours=1)
"""Valid from an hour ago: a client host whose clock is a little behind still accepts them."""


class CertificateError(ValueError):
    """A certificate, key or name that cannot serve; the message says which and why in one line."""


@dataclass(frozen=True)
class ServerPem:
    """A server's certificate (PEM, the leaf then any intermediates), its private key (PEM) and
    the root CA certificate its clients trust (PEM)."""

    certificate: bytes
    private_key: bytes
    root_ca: bytes


def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)


def general_name(name: str) -> x509.GeneralName:
    """``name`` as a subject alternative name: an IP address, or else a DNS name."""
    try:
        return x509.IPAddress(ipaddress.ip_address(name))
    except ValueError:
        return x509.DNSName(name)


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _usage(*, sign_certificates: bool) -> x509.KeyUsage:
    return x509.KeyUsage(digital_signature=not sign_certificates, content_commitment=False,
                         key_encipherment=False, data_encipherment=False, key_agreement=False,
                         key_cert_sign=sign_certificates, crl_sign=sign_certificates,
                         encipher_only=False, decipher_only=False)


def _builder(subject: x509.Name, issuer: x509.Name, public_key, days: int) -> x509.CertificateBuilder:
    now = _now()
    return (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer)
            .public_key(public_key).serial_number(x509.random_serial_number())
            .not_valid_before(now - _BACKDATE).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(public_key), critical=False))


def new_server(names: Sequence[str], run: str = "scc sil", days: int = VALID_DAYS) -> ServerPem:
    """A fresh CA and the one server certificate it signs, for ``names`` (the CA's key is
    dropped on return)."""
    if not names:
        raise CertificateError("a server certificate needs at least one name")
    ca_key, key = _key(), _key()
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"{run} run CA")])
    ca = (_builder(ca_name, ca_name, ca_key.public_key(), days)
          .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
          .add_extension(_usage(sign_certificates=True), critical=True)
          .sign(ca_key, hashes.SHA256()))
    leaf = (_builder(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, names[0])]), ca_name,
                     key.public_key(), days)
            .add_extension(x509.SubjectAlternativeName([general_name(n) for n in names]), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(_usage(sign_certificates=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return ServerPem(_cert_pem(leaf), _key_pem(key), _cert_pem(ca))


def _certificates(pem: bytes, what: str) -> list[x509.Certificate]:
    try:
        certs = x509.load_pem_x509_certificates(pem)
    except ValueError:
        certs = []
    if not certs:
        raise CertificateError(f"{what}: no PEM certificate in it")
    return certs


def _private_key(pem: bytes, what: str):
    try:
        return serialization.load_pem_private_key(pem, password=None)
    except TypeError:
        raise CertificateError(f"{what}: the private key is encrypted (give it without a passphrase)") from None
    except (ValueError, UnsupportedAlgorithm):
        raise CertificateError(f"{what}: no PEM private key in it") from None


def _public_der(key) -> bytes:
    return key.public_bytes(serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo)


def _reason(err: VerificationError) -> str:
    """The verifier's reason without the certificate it quotes."""
    return str(err).splitlines()[0].split(" (encountered processing")[0]


def check_server(pem: ServerPem, names: Sequence[str], *, valid_for: dt.timedelta = dt.timedelta(0),
                 where: tuple[str, str, str] = ("certificate", "private key", "root CA")) -> None:
    """Raise :class:`CertificateError` unless a client trusting ``pem.root_ca`` accepts
    ``pem.certificate`` for every one of ``names`` now and for ``valid_for`` more, and
    ``pem.private_key`` is the certificate's key. ``where`` names the three inputs in messages
    (their files or config fields)."""
    cert_at, key_at, ca_at = where
    leaf, *intermediates = _certificates(pem.certificate, cert_at)
    roots = _certificates(pem.root_ca, ca_at)
    key = _private_key(pem.private_key, key_at)
    if _public_der(key.public_key()) != _public_der(leaf.public_key()):
        raise CertificateError(f"{key_at}: not the key of {cert_at} (its public key differs)")
    later = _now() + valid_for
    if leaf.not_valid_after_utc < later:
        raise CertificateError(f"{cert_at}: expires {leaf.not_valid_after_utc:%Y-%m-%d %H:%M} UTC")
    for name in names:
        verifier = PolicyBuilder().store(Store(roots)).build_server_verifier(general_name(name))
        try:
            verifier.verify(leaf, intermediates)
        except VerificationError as err:
            raise CertificateError(f"{cert_at}: a client trusting {ca_at} refuses it for {name!r} "
                                   f"({_reason(err)})") from None
