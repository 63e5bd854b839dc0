"""A run's secrets: MAVLink signing keys and Zenoh credentials, per process of the graph.

``scc sil`` (and, in docker-compose, the one-shot ``secrets`` service) writes into one
directory of mode 0700:

* ``mavlink-keys.json``: the run's signing passphrase of every UAV_A and the ground-station
  passphrase (or a copy of ``sil.signing_key_file``, with a ground-station passphrase added if
  it has none), and one ``mavlink-<service>.json`` per process holding only the keys that
  process needs (the CC all of them and the ground-station one, vehicle J its own; the link
  emulator, the bridges and the evaluator none: they never parse MAVLink or only forward it);
* ``gcs-passphrase``: the ground-station passphrase alone, one line, for the operator to enter
  in MAVProxy (``signing key PASSPHRASE``) or QGroundControl: the one key of ``scc sil --gcs``;
* ``zenoh-router.json5`` (users dictionary, access control, lease) and one
  ``zenoh-<service>.json5`` per process with its credentials (:mod:`scc.bus.access`);
* when the router's links are TLS (:func:`tls_plan`, :mod:`scc.bus.tls`): the router's
  certificate ``tls-router.pem`` and key ``tls-router.key`` (generated for the run by a CA whose
  key is never written, or the given ones of ``sil.tls``) and ``tls-root-ca.pem``, which every
  client configuration trusts.

:func:`with_secrets` adds ``--zenoh-config`` and ``--key-file`` to each service's command line;
the file names are the same locally and in the containers, only the directory differs.

``python -m scc.sil.secrets --config CFG --out DIR [--listen L] [--connect C] [--keep]`` writes
them for the graph of a scenario (docker-compose runs it before any other service; ``--keep``
leaves existing secrets).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from scc.bus import access, tls
from scc.bus.certificates import CertificateError
from scc.bus.keys import Keys
from scc.mavlink.signing import KeyFileError, KeyRing, new_passphrase, write_private
from .supervisor import Service

ROUTER_SERVICE = "router"
KEYS_NAME = "mavlink-keys.json"
GCS_PASSPHRASE_NAME = "gcs-passphrase"
READY_NAME = "ready"


def _signs(name: str) -> bool:
    """Does this service sign and check MAVLink (the CC and the vehicles' own processes)?"""
    return name == "cc" or name.startswith(("uav-", "payload-"))


def _uavs_of(service: Service, all_uavs: Sequence[int]) -> list[int]:
    return list(all_uavs) if service.name == "cc" else list(service.uavs)


@dataclass(frozen=True)
class RunSecrets:
    """Where the run's secrets are; ``signing`` / ``auth`` say what is on."""

    directory: Path
    signing: bool
    auth: bool

    def zenoh(self, user: str) -> Path:
        return self.directory / f"zenoh-{user}.json5"

    def router(self) -> Path:
        return self.directory / "zenoh-router.json5"

    def keys(self, service: str) -> Path:
        return self.directory / f"mavlink-{service}.json"

    def gcs_passphrase(self) -> Path:
        return self.directory / GCS_PASSPHRASE_NAME


def tls_plan(sc, listen: str, connect: str, *, insecure: bool = False) -> tls.TlsPlan | None:
    """The router's TLS in a run of ``sc`` whose router listens on ``listen`` and whose
    processes connect to ``connect`` (the same locator but in docker-compose), or None when its
    links are plain text (``sil.tls``; ``--insecure``: off).

    Raises:
        tls.TlsPolicyError: the locators contradict ``sil.tls`` or each other.
    """
    cfg = sc.sil.tls
    on = tls.wanted(listen, "off" if insecure else cfg.mode)
    if tls.scheme(connect) != tls.scheme(listen):
        raise tls.TlsPolicyError(f"the processes would connect to {connect} but the router "
                                 f"listens on {listen}: give both tls/ or both tcp/")
    if not on and cfg.given and not insecure:
        raise tls.TlsPolicyError(f"sil.tls.certificate is given but the router would listen on "
                                 f"{listen} in plain text: give tls/{listen.partition('/')[2]}")
    if not on:
        return None
    given = (tls.GivenCertificate(Path(cfg.certificate), Path(cfg.private_key), Path(cfg.root_ca))
             if cfg.given else None)
    return tls.TlsPlan(tls.names_for(connect, cfg.names), given)


def _router_link(router: Path) -> dict | None:
    """The ``transport/link`` of a router configuration written before (None: none there)."""
    try:
        return json.loads(router.read_text())["transport"]["link"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write(directory: Path, services: Sequence[Service], keys: Keys, uavs: Sequence[int],
          listen: Sequence[str], lease_ms: int, *, signing: bool = True, auth: bool = True,
          key_file: Path | None = None, keep: bool = False,
          tls_plan: tls.TlsPlan | None = None) -> RunSecrets:
    """Generate (or, with ``keep``, reuse) the secrets of a run of ``services``; the router's
    TLS certificate and the clients' trust in it with ``tls_plan``.

    Raises:
        KeyFileError: a bad ``key_file``.
        CertificateError: a given certificate a client would refuse.
    """
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    directory.chmod(0o700)
    out = RunSecrets(directory, signing, auth)
    names = [s.name for s in services]
    if signing:
        master = directory / KEYS_NAME
        if key_file is not None:
            ring = KeyRing.read(key_file, uavs)
        elif keep and master.exists():
            ring = KeyRing.read(master, uavs)
        else:
            ring = KeyRing.generate(uavs)
        if ring.gcs is None:
            ring = replace(ring, gcs=new_passphrase())
        ring.write(master)
        write_private(out.gcs_passphrase(), ring.gcs + "\n")
        for service in services:
            if _signs(service.name):
                KeyRing({j: ring.passphrases[j] for j in _uavs_of(service, uavs)},
                        ring.gcs if service.name == "cc" else None).write(out.keys(service.name))
    files = tls.prepare(directory, tls_plan, keep) if tls_plan is not None else None
    reuse = (keep and _router_link(out.router()) == access.router_link(lease_ms, files)
             and all(out.zenoh(n).exists() for n in names if n != ROUTER_SERVICE))
    if auth and not reuse:
        access.write_secrets(directory, access.roles(services, keys), listen, lease_ms, keys.prefix,
                             tls=files)
    return out


def with_secrets(services: Sequence[Service], secrets: RunSecrets | None,
                 directory: str | None = None) -> list[Service]:
    """``services`` with their ``--zenoh-config`` / ``--key-file`` (paths under ``directory``,
    default the secrets' own; compose passes the container path)."""
    if secrets is None:
        return list(services)
    base = Path(directory) if directory is not None else secrets.directory
    at = RunSecrets(base, secrets.signing, secrets.auth)
    out = []
    for s in services:
        extra: list[str] = []
        if s.name == ROUTER_SERVICE:
            if secrets.auth:
                extra = ["--config", str(at.router())]
        else:
            if secrets.auth:
                extra += ["--zenoh-config", str(at.zenoh(s.name))]
            if secrets.signing and _signs(s.name):
                extra += ["--key-file", str(at.keys(s.name))]
        out.append(replace(s, argv=(*s.argv, *extra)))
    return out


def main(argv: list[str] | None = None) -> int:
    """Write the secrets of a scenario's process graph (docker-compose's ``secrets`` service)."""
    from ..config import ConfigError, load_scenario
    from .graph import compose_graph, compose_router, external_sil_vehicles

    ap = argparse.ArgumentParser(prog="python -m scc.sil.secrets", description=__doc__.splitlines()[0])
    ap.add_argument("--config", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--keep", action="store_true", help="keep secrets that exist already")
    ap.add_argument("--stay", action="store_true",
                    help="after writing, mark DIR/ready and wait for SIGTERM (docker-compose's "
                         "secrets service: a one-shot container exiting would end an "
                         "--abort-on-container-exit run)")
    ap.add_argument("--listen", help="where the router listens (default docker-compose's: "
                                     "tls/0.0.0.0:7447, tcp/ with sil.tls: off)")
    ap.add_argument("--connect", help="where the processes reach it, the name its TLS "
                                      "certificate holds (default: --listen if given, else "
                                      "docker-compose's tls/router:7447)")
    args = ap.parse_args(argv)
    (Path(args.out) / READY_NAME).unlink(missing_ok=True)
    try:
        sc = load_scenario(args.config)
        compose_listen, compose_connect = compose_router(sc)
        listen = args.listen or compose_listen
        connect = args.connect or (args.listen or compose_connect)
        services = compose_graph(args.config, sc)
        services += external_sil_vehicles(sc)
        write(Path(args.out), services, Keys(sc.sil.key_prefix), list(range(1, sc.n_uav + 1)),
              (listen,), access.lease_ms(sc.sil.lockstep_timeout_s),
              key_file=Path(sc.sil.signing_key_file) if sc.sil.signing_key_file else None,
              keep=args.keep, tls_plan=tls_plan(sc, listen, connect))
    except (ConfigError, KeyFileError, CertificateError, tls.TlsPolicyError, OSError) as err:
        print(f"secrets: error: {err}", file=sys.stderr)
        return 2
    print(f"secrets written to {args.out}", file=sys.stderr, flush=True)
    if args.stay:
        (Path(args.out) / READY_NAME).touch()
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        while True:
            signal.pause()
    return 0


if __name__ == "__main__":
    sys.exit(main())
