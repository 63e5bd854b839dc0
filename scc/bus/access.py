"""Who may say what on the SIL's Zenoh network: one user per process, and the router's ACL.

Every SIL process joins the router with its own user name and password (Zenoh ``usrpwd``
authentication: a client without valid credentials cannot join), and the router's access
control (Zenoh ``access_control``, default deny) lets each user publish only its own keys and
receive only what it needs:

==================  ==============================================  ===========================================
user                may put                                         may receive
==================  ==============================================  ===========================================
``cc``              clock, cc/tx, link/alloc                         cc/rx, link/csi, link/slot_done, link/stats, eval/*, uav/*/stats
``link-emulator``   clock/air, uav/*/rx, cc/rx, link/csi,            clock, link/alloc, link/control, uav/*/tx,
                    link/slot_done, link/stats                       uav/*/sense, cc/tx
``evaluator``       eval/errors, eval/summary                        clock/air, truth/*
``uav-J``           uav/J/tx, uav/J/sense, truth/J, uav/J/stats      clock/air, uav/J/rx (its own J only)
``bridge-J``        uav/J/tx, truth/J                                clock/air, uav/J/rx
``payload-J``       uav/J/tx, uav/J/sense, uav/J/stats               clock/air, uav/J/rx, truth/J
``operator``        link/control (fault injection)                   everything (read only)
``launcher``        _probe/* (the router check)                      _probe/*, link/stats
==================  ==============================================  ===========================================

Every user is told which key expressions are subscribed to (not what is said on them): the
processes publish through declared publishers, which send only once the router has told them of
a matching subscriber.

:func:`write_secrets` writes, into a directory of mode 0700, the router's configuration (users
dictionary, ACL, listen endpoints, lease, TLS certificate) and one client configuration per
user (its credentials, the root CA it trusts, mode 0600); every process takes its file with
``--zenoh-config``.
"""
from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from scc import atomic
from scc.bus.keys import Keys
from scc.bus.tls import TlsFiles

OPERATOR = "operator"
LAUNCHER = "launcher"
_USER = re.compile(r"^[a-z][a-z0-9_-]{0,63}$")


@dataclass(frozen=True)
class Role:
    """A Zenoh user and the key expressions it may put and receive."""

    user: str
    puts: tuple[str, ...]
    receives: tuple[str, ...]

    def __post_init__(self) -> None:
        if not _USER.match(self.user):
            raise ValueError(f"invalid Zenoh user name {self.user!r}")


def role_of(service: str, k: Keys, uavs: tuple[int, ...] = ()) -> Role:
    """The role of a service of the process graph (see :mod:`scc.sil.graph`); ``uavs``: the
    UAV_A a vehicle process, bridge or payload speaks for."""
    p = k.prefix
    if service == "cc":
        return Role(service, (k.clock(), k.cc_tx(), k.link_alloc()),
                    (k.cc_rx(), k.link_csi(), k.link_slot_done(), k.link_stats(), f"{p}/eval/*",
                     k.uav_stats_all()))
    if service == "link-emulator":
        return Role(service, (k.clock_air(), f"{p}/uav/*/rx", k.cc_rx(), k.link_csi(),
                              k.link_slot_done(), k.link_stats()),
                    (k.clock(), k.link_alloc(), k.link_control(), k.uav_tx_all(), k.uav_sense_all(),
                     k.cc_tx()))
    if service == "evaluator":
        return Role(service, (k.eval_errors(), k.eval_summary()), (k.clock_air(), k.truth_all()))
    if service.startswith(("uav-", "bridge-", "payload-")) and not uavs:
        raise ValueError(f"service {service!r} names no UAV_A")
    if service.startswith("uav-"):
        ids = uavs
        puts = [key for j in ids for key in (k.uav_tx(j), k.uav_sense(j), k.truth(j), k.uav_stats(j))]
        return Role(service, tuple(puts), (k.clock_air(), *(k.uav_rx(j) for j in ids)))
    if service.startswith("bridge-"):
        (j,) = uavs
        return Role(service, (k.uav_tx(j), k.truth(j)), (k.clock_air(), k.uav_rx(j)))
    if service.startswith("payload-"):
        (j,) = uavs
        return Role(service, (k.uav_tx(j), k.uav_sense(j), k.uav_stats(j)),
                    (k.clock_air(), k.uav_rx(j), k.truth(j)))
    if service == OPERATOR:
        return Role(service, (k.link_control(),), (f"{p}/**",))
    if service == LAUNCHER:
        return Role(service, (f"{p}/_probe/*",), (f"{p}/_probe/*", k.link_stats()))
    raise ValueError(f"no Zenoh role for service {service!r}")


def roles(services: Iterable, k: Keys) -> list[Role]:
    """The roles of ``services`` (supervisor Services) plus the operator's and the launcher's."""
    out = [role_of(s.name, k, s.uavs) for s in services if s.name != "router"]
    return out + [role_of(OPERATOR, k), role_of(LAUNCHER, k)]


def acl(all_roles: Sequence[Role], prefix: str = Keys().prefix) -> dict:
    """The router's ``access_control`` section: default deny, each user its own rules.

    Every user also hears of the subscriptions under ``prefix`` (egress ``declare_subscriber``:
    which key expressions are listened to, never a sample). Without that, the router never tells
    a declared publisher that anyone listens, and the publisher sends nothing."""
    rules, subjects, policies = [], [], []
    for i, role in enumerate(all_roles):
        put_id, recv_id, subj = f"r{i}-put", f"r{i}-recv", f"s{i}"
        rules.append({"id": put_id, "messages": ["put"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": list(role.puts)})
        rules.append({"id": recv_id, "messages": ["put", "declare_subscriber"], "flows": ["egress"],
                      "permission": "allow", "key_exprs": list(role.receives)})
        rules.append({"id": f"r{i}-sub", "messages": ["declare_subscriber"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": list(role.receives)})
        rules.append({"id": f"r{i}-match", "messages": ["declare_subscriber"], "flows": ["egress"],
                      "permission": "allow", "key_exprs": [f"{prefix}/**"]})
        subjects.append({"id": subj, "usernames": [role.user]})
        policies.append({"rules": [put_id, recv_id, f"r{i}-sub", f"r{i}-match"], "subjects": [subj]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def lease_ms(lockstep_timeout_s: float) -> int:
    """A Zenoh lease longer than any lockstep wait (a paused run must not lose its session)."""
    return int(max(10.0, 3.0 * lockstep_timeout_s) * 1000)


@dataclass(frozen=True)
class Secrets:
    """Where :func:`write_secrets` put the router's and every user's configuration."""

    directory: Path
    router: Path
    users: dict[str, Path]

    def client(self, user: str) -> Path:
        try:
            return self.users[user]
        except KeyError:
            raise ValueError(f"no Zenoh credentials for {user!r} in {self.directory}") from None


def router_link(lease: int, tls: TlsFiles | None = None) -> dict:
    """The router configuration's ``transport/link``: the lease, and its TLS certificate."""
    return {"tx": {"lease": lease}, **(tls.router_link() if tls else {})}


def _client_link(lease: int, tls: TlsFiles | None) -> dict:
    return {"tx": {"lease": lease}, **(tls.client_link() if tls else {})}


def _write_private(path: Path, obj: dict) -> None:
    atomic.write_text(path, json.dumps(obj, indent=1), private=True)


def write_secrets(directory: Path, all_roles: Sequence[Role], listen: Sequence[str],
                  lease: int, prefix: str = Keys().prefix, tls: TlsFiles | None = None) -> Secrets:
    """A fresh password per user; the router's config (dictionary + ACL) and the clients',
    with the router's TLS certificate and the clients' trust in its CA if ``tls``
    (:mod:`scc.bus.tls`)."""
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(directory, 0o700)
    passwords = {role.user: secrets.token_urlsafe(24) for role in all_roles}
    dictionary = directory / "zenoh-users.txt"
    atomic.write_text(dictionary, "".join(f"{user}:{pw}\n" for user, pw in passwords.items()), private=True)
    router = directory / "zenoh-router.json5"
    _write_private(router, {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(dictionary)}},
                      "link": router_link(lease, tls)},
        "access_control": acl(all_roles, prefix),
    })
    users = {}
    for user, pw in passwords.items():
        path = directory / f"zenoh-{user}.json5"
        _write_private(path, {"transport": {"auth": {"usrpwd": {"user": user, "password": pw}},
                                            "link": _client_link(lease, tls)}})
        users[user] = path
    return Secrets(directory, router, users)
