"""MAVLink 2 message signing on every CC <-> vehicle link (https://mavlink.io/en/guide/message_signing.html).

Keys
    One secret key per UAV_A (per link j), from a key file: JSON ``{"format":
    "scc-mavlink-keys/1", "passphrases": {"1": "...", "2": "...", ...}}``, mode 0600. The
    32-byte key of vehicle j is SHA-256 of its passphrase, exactly as MAVProxy's ``signing
    setup PASSPHRASE`` (and QGroundControl) derive a key, so an operator can give a ground
    station or a real autopilot the same key. ``scc sil`` generates a fresh file per run
    (``<out>/secrets/mavlink-keys.json``) unless ``sil.signing.key_file`` names one.

    The ground-station key: an optional ``"gcs": "..."`` passphrase in the same file is the one
    key of the ground stations on the CC's ``--gcs`` output (MAVProxy ``signing key
    PASSPHRASE``): the CC accepts from that link only frames signed with it and passes them on
    signed with the addressed vehicle's own key, as MAVProxy signs its master link.

What a signed link accepts
    Only MAVLink 2 frames carrying a valid signature under the link's key with a timestamp
    newer than the last one seen on that (link id, system, component) stream: unsigned frames
    (every MAVLink 1 frame among them) are rejected as ``unsigned``, a wrong signature as
    ``bad_signature``, an old or repeated timestamp as ``replayed``. pymavlink's own check
    records a stream's timestamp before it verifies the signature, so one forged frame with a
    far-future timestamp would lock the genuine sender out; :func:`secure` replaces it with a
    check that verifies first.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from types import MethodType

from .. import atomic

KEY_FILE_FORMAT = "scc-mavlink-keys/1"
_EPOCH_2015 = 1420070400
_NEW_STREAM_WINDOW = 6000 * 1000     # 1 minute in 10 us units, as pymavlink and the C library
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01


class KeyFileError(ValueError):
    """A key file is unreadable or malformed; the message names the file and the problem."""


def key_of(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase (SHA-256, as MAVProxy's ``signing setup``)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


@dataclass(frozen=True)
class KeyRing:
    """The signing passphrase of every UAV_A link, and of the ground-station link (or None)."""

    passphrases: dict[int, str]
    gcs: str | None = None

    def key(self, uav: int) -> bytes:
        try:
            return key_of(self.passphrases[uav])
        except KeyError:
            raise KeyFileError(f"no signing key for UAV_A {uav}") from None

    def gcs_key(self) -> bytes | None:
        """The ground-station link's key, None if this ring has none."""
        return None if self.gcs is None else key_of(self.gcs)

    @classmethod
    def generate(cls, uavs) -> "KeyRing":
        return cls({int(j): new_passphrase() for j in uavs}, new_passphrase())

    def write(self, path: Path) -> None:
        """Write the key file with mode 0600 (created so, never world-readable in between)."""
        obj: dict = {"format": KEY_FILE_FORMAT,
                     "passphrases": {str(j): p for j, p in sorted(self.passphrases.items())}}
        if self.gcs is not None:
            obj["gcs"] = self.gcs
        write_private(path, json.dumps(obj, indent=1) + "\n")

    @classmethod
    def read(cls, path: Path, uavs) -> "KeyRing":
        """Load a key file holding a passphrase for every UAV_A in ``uavs``."""
        path = Path(path)
        try:
            mode = path.stat().st_mode & 0o777
            obj = json.loads(path.read_text())
        except FileNotFoundError:
            raise KeyFileError(f"{path}: no such key file") from None
        except (OSError, ValueError, UnicodeDecodeError) as err:
            raise KeyFileError(f"{path}: not a readable JSON key file ({err})") from None
        if mode & 0o077:
            raise KeyFileError(f"{path}: mode {mode:o} lets others read the keys; chmod 600 it")
        if not isinstance(obj, dict) or obj.get("format") != KEY_FILE_FORMAT:
            raise KeyFileError(f"{path}: format must be {KEY_FILE_FORMAT!r}")
        raw = obj.get("passphrases")
        if not isinstance(raw, dict):
            raise KeyFileError(f"{path}: 'passphrases' must map UAV_A ids to passphrases")
        out = {}
        for name, phrase in raw.items():
            if not (isinstance(name, str) and name.isdigit() and _is_passphrase(phrase)):
                raise KeyFileError(f"{path}: passphrases[{name!r}] must be a string of >= 8 characters")
            out[int(name)] = phrase
        missing = sorted(set(uavs) - set(out))
        if missing:
            raise KeyFileError(f"{path}: no passphrase for UAV_A {missing[0]}")
        gcs = obj.get("gcs")
        if gcs is not None and not _is_passphrase(gcs):
            raise KeyFileError(f"{path}: 'gcs' must be a string of >= 8 characters")
        return cls(out, gcs)


def new_passphrase() -> str:
    """A fresh random passphrase (128 bits, hex: easy to type into a ground station)."""
    return secrets.token_hex(16)


def write_private(path: Path, text: str) -> None:
    """Write a secret file with mode 0600 in a folder of mode 0700."""
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    atomic.write_text(path, text, private=True)


def _is_passphrase(value) -> bool:
    return isinstance(value, str) and len(value) >= 8


def now_timestamp() -> int:
    """A signing timestamp for now: 10 us units since 1 January 2015 (GMT)."""
    return int((max(time.time(), _EPOCH_2015) - _EPOCH_2015) * 100_000)


def secure(mav, key: bytes, link_id: int = 0, timestamp: int | None = None) -> None:
    """Sign everything ``mav`` (a pymavlink MAVLink object) packs, and accept only frames that
    are validly signed under ``key`` and not replayed. Reasons land in ``mav.signing_rejects``
    (kept over a change of key). The signing clock goes to ``timestamp`` if given (a key set up
    over MAVLink brings its own), else to now unless it is ahead already."""
    s = mav.signing
    s.secret_key = key
    s.sign_outgoing = True
    s.allow_unsigned_callback = None
    s.link_id = link_id & 0xFF
    s.timestamp = max(s.timestamp, now_timestamp()) if timestamp is None else timestamp
    if not hasattr(mav, "signing_rejects"):
        mav.signing_rejects = {"unsigned": 0, "bad_signature": 0, "replayed": 0}
    mav.check_signature = MethodType(_check_signature, mav)


def unsecure(mav) -> None:
    """Signing off on ``mav``: it packs unsigned frames and accepts any (SETUP_SIGNING with an
    all-zero key and timestamp). Its refusal counts so far are kept."""
    s = mav.signing
    s.secret_key = None
    s.sign_outgoing = False
    s.allow_unsigned_callback = None
    s.link_id = 0
    mav.__dict__.pop("check_signature", None)


def is_signing(mav) -> bool:
    """Does ``mav`` sign and check (a key is installed)?"""
    return mav.signing.secret_key is not None


def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """Signature first, then the stream's timestamp (pymavlink does the reverse)."""
    digest = hashlib.sha256(self.signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
    if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
        self.signing_rejects["bad_signature"] += 1
        return False
    link_id = msgbuf[-13]
    tlow, thigh = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
    timestamp = tlow + (thigh << 32)
    stream = (link_id, src_system, src_component)
    last = self.signing.stream_timestamps.get(stream)
    if last is not None and timestamp <= last:
        self.signing_rejects["replayed"] += 1
        return False
    if last is None and timestamp + _NEW_STREAM_WINDOW < self.signing.timestamp:
        self.signing_rejects["replayed"] += 1           # a new stream from more than 1 min ago
        return False
    self.signing.stream_timestamps[stream] = timestamp
    self.signing.timestamp = max(self.signing.timestamp, timestamp)
    return True


def is_signed(frame: bytes) -> bool:
    """Does this raw frame carry a MAVLink 2 signature?"""
    return len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & _IFLAG_SIGNED)
