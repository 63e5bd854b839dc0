"""Zenoh session helpers shared by every SIL process.

All SIL processes are Zenoh *clients* of one router (``python -m
link_emulator.router`` locally, ``zenohd`` in docker-compose). Sessions opened
here never scout (multicast scouting and gossip are off), never listen, and
connect only to the endpoints they are given, so a local run stays on loopback.

Ordering. The lockstep design relies on samples published by one session
arriving at a subscribing session in publication order, across keys. Zenoh
keeps that order on the wire (one reliable link, one priority, blocking
congestion control), but zenoh-python by default runs each subscriber's
callback on its own Python thread, which re-orders samples *between*
subscribers. :class:`Bus` instead takes every sample on the Zenoh receive
thread and only appends it to a queue there (never blocking that thread: a
receive thread blocked in a put stalls the whole router path). Queues from
:meth:`Bus.subscribe_queue` are filled directly; callbacks from
:meth:`Bus.subscribe` run on one dispatcher thread per :class:`Bus`, in
arrival order across all of its subscriptions, and may block or publish.
"""

from __future__ import annotations

import json
import logging
import queue
import re
import threading
import time
import uuid
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Callable, NamedTuple

import zenoh

from scc.bus.keys import Keys

_LOG = logging.getLogger(__name__)

Payload = bytes | bytearray | memoryview | str
"""What :meth:`Bus.put` accepts; ``str`` is sent UTF-8 encoded."""

Callback = Callable[..., Any]
"""Subscriber callback: ``callback(key, payload)`` (``callback(sample)`` with ``samples=True``)."""

class Sample(NamedTuple):
    """One received sample: its concrete key, its payload and its attachment (None if none)."""

    key: str
    payload: bytes
    attachment: bytes | None = None


Message = Sample
"""What a queue from :meth:`Bus.subscribe_queue` holds."""

ROUTER_READY_PREFIX = "zenoh router listening on "
"""What the embedded router prints on stderr once it listens (the launcher waits for it)."""

DEFAULT_LEASE_MS = 60_000
"""Zenoh lease: a session silent this long is closed. Zenoh's own default (10 s) is shorter than
a lockstep wait may be (``sil.lockstep_timeout_s``), so a paused run would lose its sessions
silently; the launcher's configs set 3 x the lockstep timeout (at least 10 s)."""

DEFAULT_CONNECT_TIMEOUT_S = 10.0
"""How long :func:`open_session` keeps retrying a router that is not up yet."""

CONNECT_RETRY = {"period_init_ms": 100, "period_max_ms": 250, "period_increase_factor": 1.5}
"""How often :func:`open_session` tries a router that is not up yet. Zenoh's own backoff (1 s,
then 2 and 4 s) left a client that started before its router (an operator, a tool attaching to
a run) unconnected up to 4 s after the router listened, longer than a short lockstep run lasts;
on loopback a try every 250 ms at most costs nothing."""


@dataclass(frozen=True)
class ZenohEndpoint:
    """Where and how a SIL process attaches to the Zenoh network.

    Attributes:
        connect: Zenoh locators to connect to, e.g. ``("tcp/127.0.0.1:7447",)``.
        mode: Zenoh session mode, ``"client"`` for every SIL process.
        config_file: a Zenoh JSON5 configuration underneath (credentials, lease, TLS).
    """

    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    mode: str = "client"
    config_file: str | None = None

    def __post_init__(self) -> None:
        if isinstance(self.connect, str):
            raise TypeError("ZenohEndpoint.connect must be a tuple of locators, not a str")
        if not self.connect:
            raise ValueError("ZenohEndpoint.connect must name at least one locator")
        for loc in self.connect:
            if "/" not in loc or loc.startswith("/"):
                raise ValueError(f"invalid Zenoh locator {loc!r} (expected e.g. tcp/127.0.0.1:7447)")
        if self.mode not in ("client", "peer"):
            raise ValueError(f"mode must be 'client' or 'peer', got {self.mode!r}")

    @classmethod
    def parse(cls, text: str, mode: str = "client", config_file: str | None = None) -> ZenohEndpoint:
        """Build an endpoint from a ``--connect`` argument (comma-separated locators)."""
        locs = tuple(part.strip() for part in text.split(",") if part.strip())
        return cls(connect=locs, mode=mode, config_file=config_file)

    def describe(self) -> str:
        """The locators as one comma-separated string (for messages)."""
        return ",".join(self.connect)


def zenoh_reason(exc: BaseException) -> str:
    """A Zenoh error message without the trailing Rust source location."""
    return re.sub(r"\s*at \S+\.rs:\d+\.?", "", str(exc)).strip() or type(exc).__name__


def _base_config(mode: str, config_file: str | None = None) -> zenoh.Config:
    """A config in ``mode`` with every form of discovery switched off, on top of
    ``config_file`` (a Zenoh JSON5 configuration: credentials, ACL, lease, TLS ...) if given."""
    if config_file is None:
        cfg = zenoh.Config()
    else:
        try:
            cfg = zenoh.Config.from_file(str(config_file))
        except (zenoh.ZError, OSError, ValueError) as exc:
            raise ConnectionError(f"Zenoh config {config_file}: {zenoh_reason(exc)}") from None
    cfg.insert_json5("mode", json.dumps(mode))
    if config_file is None:                 # a config file sets its own (the run's lease)
        cfg.insert_json5("transport/link/tx/lease", str(DEFAULT_LEASE_MS))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def client_config(endpoint: ZenohEndpoint, timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> zenoh.Config:
    """The Zenoh configuration :func:`open_session` uses for ``endpoint``.

    ``timeout_s`` bounds how long opening retries to reach a router that is not
    listening yet (0 tries exactly once).
    """
    cfg = _base_config(endpoint.mode, endpoint.config_file)
    cfg.insert_json5("connect/endpoints", json.dumps(list(endpoint.connect)))
    cfg.insert_json5("connect/timeout_ms", str(max(0, int(timeout_s * 1000))))
    cfg.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    cfg.insert_json5("listen/endpoints", "[]")
    return cfg


def router_config(listen: tuple[str, ...], config_file: str | None = None) -> zenoh.Config:
    """The Zenoh configuration of the embedded router listening on ``listen`` (on top of
    ``config_file``: users, access control, lease, TLS)."""
    if not listen:
        raise ValueError("a router needs at least one listen endpoint")
    cfg = _base_config("router", config_file)
    cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
    cfg.insert_json5("connect/endpoints", "[]")
    return cfg


def open_session(endpoint: ZenohEndpoint = ZenohEndpoint(),
                 timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> zenoh.Session:
    """Open a Zenoh session attached only to ``endpoint.connect``.

    Raises:
        ConnectionError: if no router answered within ``timeout_s``.
    """
    try:
        return zenoh.open(client_config(endpoint, timeout_s))
    except zenoh.ZError as exc:
        why = zenoh_reason(exc)
        if endpoint.config_file is not None:
            why += (" (a router refuses wrong or missing credentials like this, and a client "
                    "refuses a TLS router whose certificate it does not trust)")
        raise ConnectionError(f"no Zenoh router at {endpoint.describe()}: {why}") from exc


class Bus:
    """Publish/subscribe on one Zenoh session, with plain ``(key, bytes)`` messages.

    Puts are reliable and block rather than drop when the transmit queue is
    full. Received samples keep their arrival order across all subscriptions
    of the bus (see the module docstring). Use as a context manager or call
    :meth:`close`.
    """

    _STOP = object()

    def __init__(self, session: zenoh.Session, *, owns_session: bool = True) -> None:
        """Wrap ``session``; :meth:`close` closes it when ``owns_session``."""
        self._session = session
        self._owns_session = owns_session
        self._subscribers: list[zenoh.Subscriber] = []
        self._lock = threading.Lock()
        self._closed = False
        self._inbox: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._dispatcher: threading.Thread | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}

    @classmethod
    def connect(cls, endpoint: ZenohEndpoint = ZenohEndpoint(),
                timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> Bus:
        """Open a session with :func:`open_session` and wrap it."""
        return cls(open_session(endpoint, timeout_s))

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session."""
        return self._session

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._closed

    def connected(self) -> bool:
        """Is the session still attached to a router (its lease not expired)?"""
        try:
            return not self._closed and bool(self._session.info.routers_zid())
        except zenoh.ZError:
            return False

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("Bus is closed")

    def put(self, key: str, payload: Payload, attachment: bytes | None = None) -> None:
        """Publish ``payload`` (bytes, or str sent as UTF-8) on ``key``, with an optional attachment.

        Each key gets a declared publisher on first use (half the cost of ``Session.put`` per
        sample, which resolves the key expression every time: it matters at thousands of frames
        per second)."""
        self._check_open()
        data = payload.encode("utf-8") if isinstance(payload, str) else bytes(payload)
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publisher(key)
        if attachment is None:
            pub.put(data)
        else:
            pub.put(data, attachment=bytes(attachment))

    def _publisher(self, key: str) -> zenoh.Publisher:
        with self._lock:
            pub = self._publishers.get(key)
            if pub is None:
                pub = self._session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK)
                self._publishers[key] = pub
            return pub

    def put_json(self, key: str, obj: Any) -> None:
        """Publish ``obj`` as compact UTF-8 JSON on ``key``."""
        self.put(key, json.dumps(obj, separators=(",", ":"), allow_nan=False))

    def _declare(self, key: str, on_message: Callable[[Sample], None]) -> zenoh.Subscriber:
        """Subscribe with ``on_message`` run on the Zenoh receive thread (must not block)."""
        self._check_open()

        def on_sample(sample: zenoh.Sample) -> None:
            att = sample.attachment
            on_message(Sample(str(sample.key_expr), sample.payload.to_bytes(),
                              None if att is None else att.to_bytes()))

        # indirect=False: run on the receive thread, so that samples of all the
        # subscriptions of this session are handled in arrival order.
        handler = zenoh.handlers.Callback(on_sample, indirect=False)
        sub = self._session.declare_subscriber(key, handler)
        with self._lock:
            self._subscribers.append(sub)
        return sub

    def subscribe(self, key: str, callback: Callback) -> zenoh.Subscriber:
        """Call ``callback(key, payload)`` for every sample matching ``key``.

        ``key`` may be a wildcard expression; the callback receives the concrete
        key of each sample. Callbacks run one at a time on the bus's dispatcher
        thread, in arrival order across all subscriptions; they may block and
        publish. Exceptions they raise are logged and swallowed.
        """
        self._check_open()
        with self._lock:
            if self._dispatcher is None:
                self._dispatcher = threading.Thread(target=self._dispatch, name="bus-dispatch", daemon=True)
                self._dispatcher.start()
        inbox = self._inbox
        return self._declare(key, lambda s: inbox.put((callback, s)))

    def _dispatch(self) -> None:
        while True:
            item = self._inbox.get()
            if item is self._STOP:
                return
            callback, sample = item
            try:
                callback(sample.key, sample.payload)
            except Exception:  # noqa: BLE001 - one bad message must not stop the dispatcher
                _LOG.exception("subscriber callback for %s failed", sample.key)

    def subscribe_queue(self, key: str, q: queue.SimpleQueue | queue.Queue | None = None
                        ) -> queue.SimpleQueue | queue.Queue:
        """Queue every sample matching ``key`` as a :class:`Sample` ``(key, payload, attachment)``.

        The queue (a ``queue.SimpleQueue``, a third of ``queue.Queue``'s cost per sample, unless
        one is given) is unbounded and filled on the Zenoh receive thread. Passing
        the same ``q`` for several keys merges them into one queue in arrival
        order (FIFO across keys from one publishing session).
        """
        target = queue.SimpleQueue() if q is None else q
        self._declare(key, target.put)
        return target

    def close(self, timeout_s: float = 5.0) -> None:
        """Undeclare all subscribers, stop the dispatcher, close the session; idempotent.

        Waits at most ``timeout_s`` for a callback that is still running.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subs, self._subscribers = self._subscribers, []
            pubs, self._publishers = list(self._publishers.values()), {}
            dispatcher = self._dispatcher
        for pub in pubs:
            try:
                pub.undeclare()
            except zenoh.ZError:
                pass
        for sub in subs:
            try:
                sub.undeclare()
            except zenoh.ZError:
                pass
        if dispatcher is not None:
            self._inbox.put(self._STOP)
            if dispatcher is not threading.current_thread():
                dispatcher.join(timeout_s)
        if self._owns_session:
            self._session.close()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _open_for_probe(endpoint: ZenohEndpoint, deadline: float) -> zenoh.Session:
    remaining = max(0.0, deadline - time.monotonic())
    return zenoh.open(client_config(endpoint, min(remaining, 1.0)))


def wait_for_router(endpoint: ZenohEndpoint = ZenohEndpoint(), timeout_s: float = 10.0,
                    keys: Keys = Keys()) -> None:
    """Return once a router at ``endpoint`` accepts sessions and forwards samples.

    Opens two sessions (a session delivers its own puts to its own subscribers
    locally, so one would prove nothing), subscribes to a fresh probe key on
    one and puts on it from the other until the sample comes through.

    Raises:
        ConnectionError: ``"no Zenoh router at <locators>: <reason>"`` if that
            did not succeed within ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    probe = keys.probe(uuid.uuid4().hex)
    last_error = "timed out"
    while time.monotonic() < deadline:
        try:
            listener = Bus(_open_for_probe(endpoint, deadline))
        except zenoh.ZError as exc:
            last_error = zenoh_reason(exc)
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
            continue
        with listener:
            got = listener.subscribe_queue(probe)
            try:
                talker = Bus(_open_for_probe(endpoint, deadline))
            except zenoh.ZError as exc:
                last_error = zenoh_reason(exc)
                continue
            with talker:
                while time.monotonic() < deadline:
                    talker.put(probe, b"probe")
                    try:
                        got.get(timeout=min(0.1, max(0.001, deadline - time.monotonic())))
                        return
                    except queue.Empty:
                        last_error = "sessions opened but the probe sample was not forwarded"
    raise ConnectionError(f"no Zenoh router at {endpoint.describe()}: {last_error}")
