"""The zenoh set-up of a deployment: peers on loopback, or a router with users and an ACL.

Without a router, every process is a peer on loopback (multicast scouting on ``lo`` only).
With ``router = true`` the launcher runs an embedded router; processes connect to it as
clients, each from its own address (``process.host``, 127.0.0.x standing in for hosts), with
multicast off, so that all traffic crosses the router. With ``users`` the router demands a
user name and password, and with ``acl`` it enforces rights per user (default: deny):

- ``read``: subscribe to anything of the namespace, query ports, interfaces and liveliness;
- ``call``: send requests (``<ns>/*/rq/**``) and receive their replies;
- ``write``: publish on ports (``<ns>/*/port/**``), i.e. feed in ports by hand.

The components' own user (``component_user``) may do everything. The launcher may add
accounts of its own (:class:`Account`: the Foxglove server's, with no more rights than it
serves). A denied message is dropped by the router: the client sees silence, and says "not
running, or access denied".
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path

import zenoh

from genomz.deploy.specs import Deployment
from genomz.process import PASSWORD_ENV
from genomz.transport import ZenohSettings, open_session

__all__ = ["Account", "free_port", "router_settings", "member_settings", "acl_config", "open_router", "write_owner_only",
           "router_endpoint", "client_env", "process_env", "USERS_FILE"]

USERS_FILE = "zenoh-users.txt"
"""The router's user file, in the run folder while the router opens (zenoh reads it then)."""

ALL_MESSAGES = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


@dataclass(frozen=True)
class Account:
    """A user the launcher adds to the router's for one run: its password made for the run."""
    user: str
    password: str
    rights: tuple[str, ...]


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _verbatim_keys(ns: str) -> list[str]:
    """Keys with '@' chunks, which '**' does not match: they must be named."""
    return [f"{ns}/@alive/**", f"{ns}/@clock", f"{ns}/@clock/**", f"{ns}/*/@interface",
            f"{ns}/*/rq/@result/*"]


def acl_config(d: Deployment, accounts: tuple[Account, ...] = ()) -> dict:
    ns = d.namespace
    everything = ["**"] + _verbatim_keys(ns)
    rules = [
        {"id": "all", "permission": "allow", "flows": ["ingress", "egress"], "messages": ALL_MESSAGES,
         "key_exprs": everything},
        {"id": "read-declare", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": [f"{ns}/**"] + _verbatim_keys(ns)},
        {"id": "read-query", "permission": "allow", "flows": ["ingress"], "messages": ["query"],
         "key_exprs": [f"{ns}/*/port/**", f"{ns}/*/@interface"]},
        {"id": "read-receive", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "reply", "liveliness_token"],
         "key_exprs": [f"{ns}/*/port/**", f"{ns}/*/trace/**", f"{ns}/*/@interface"] + _verbatim_keys(ns)[:3]},
        {"id": "call", "permission": "allow", "flows": ["ingress", "egress"], "messages": ["query", "reply"],
         "key_exprs": [f"{ns}/*/rq/*", f"{ns}/*/rq/@result/*"]},
        {"id": "write", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": [f"{ns}/*/port/**"]},
    ]
    users = dict(d.zenoh.acl)
    users.update({a.user: list(a.rights) for a in accounts})
    users[d.zenoh.component_user or ""] = ["all"]
    subjects, policies = [], []
    for user, rights in users.items():
        if not user:
            continue
        subjects.append({"id": f"user-{user}", "usernames": [user]})
        rule_ids = ["all"] if rights == ["all"] else [
            rid for right in rights for rid in ({"read": ["read-declare", "read-query", "read-receive"],
                                                 "call": ["call"], "write": ["write"]}[right])]
        policies.append({"id": f"policy-{user}", "rules": rule_ids, "subjects": [f"user-{user}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def router_settings(d: Deployment, port: int, run_dir: Path, accounts: tuple[Account, ...] = ()) -> ZenohSettings:
    extra: dict[str, str] = {}
    if d.zenoh.users:
        users_file = run_dir / USERS_FILE
        passwords = {**d.zenoh.users, **{a.user: a.password for a in accounts}}
        write_owner_only(users_file, "".join(f"{u}:{p}\n" for u, p in passwords.items()))
        extra["transport/auth/usrpwd/dictionary_file"] = json.dumps(str(users_file))
    if d.zenoh.acl:
        extra["access_control"] = json.dumps(acl_config(d, accounts))
    scheme = "tls" if d.zenoh.tls else "tcp"
    if d.zenoh.tls:
        for key in ("listen_certificate", "listen_private_key", "root_ca_certificate"):
            if key in d.zenoh.tls:
                extra[f"transport/link/tls/{key}"] = json.dumps(str(d.base / d.zenoh.tls[key]))
    return ZenohSettings(mode="router", listen=[f"{scheme}/127.0.0.1:{port}"], multicast=False, extra=extra)


def open_router(d: Deployment, port: int, run_dir: Path, accounts: tuple[Account, ...] = ()) -> zenoh.Session:
    """The deployment's router; its user file (every password) exists only while it opens."""
    try:
        return open_session(router_settings(d, port, run_dir, accounts))
    finally:
        with contextlib.suppress(FileNotFoundError):
            (run_dir / USERS_FILE).unlink()


def write_owner_only(path: Path, text: str) -> None:
    """Create ``path`` readable by its owner only from the start (0600), replacing any file
    (one already there would keep its mode through ``O_TRUNC``)."""
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    with os.fdopen(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "w") as f:
        f.write(text)


def member_settings(d: Deployment, router_port: int | None, host: str, user: str | None = None,
                    password: str | None = None) -> ZenohSettings:
    """Settings of a process (or the launcher's client) of this deployment; without ``password``,
    the user only (the process takes its password from its environment)."""
    if router_port is None:
        listen = [f"tcp/{host}:0"] if host != "127.0.0.1" else list(d.zenoh.listen)
        return ZenohSettings(listen=listen, connect=list(d.zenoh.connect))
    scheme = "tls" if d.zenoh.tls else "tcp"
    extra: dict[str, str] = {}
    if user:
        extra["transport/auth/usrpwd/user"] = json.dumps(user)
    if user and password is not None:
        extra["transport/auth/usrpwd/password"] = json.dumps(password)
    if d.zenoh.tls and "root_ca_certificate" in d.zenoh.tls:
        extra["transport/link/tls/root_ca_certificate"] = json.dumps(str(d.base / d.zenoh.tls["root_ca_certificate"]))
    return ZenohSettings(mode="client", listen=[], multicast=False, extra=extra,
                         connect=[f"{scheme}/127.0.0.1:{router_port}#bind={host}:0"])


def router_endpoint(d: Deployment, router_port: int) -> str:
    """Where the launcher's router listens, as a client names it."""
    return f"{'tls' if d.zenoh.tls else 'tcp'}/127.0.0.1:{router_port}"


def client_env(d: Deployment, router_port: int | None) -> dict[str, str]:
    """The environment that lets a genomz client process join this deployment's network."""
    env = dict(os.environ)
    z = d.zenoh
    if router_port is not None:
        env["GENOMZ_ZENOH_CONNECT"] = router_endpoint(d, router_port)
        if z.component_user:
            env["GENOMZ_ZENOH_USER"] = z.component_user
            env["GENOMZ_ZENOH_PASSWORD"] = z.users.get(z.component_user, "")
        if "root_ca_certificate" in z.tls:
            env["GENOMZ_ZENOH_TLS_ROOT_CA"] = str(d.base / z.tls["root_ca_certificate"])
    return env


def process_env(d: Deployment) -> dict[str, str]:
    """A process's environment: the launcher's, with the components' password when the
    router demands one (read by genomz.process, never written in the run folder)."""
    env = {k: v for k, v in os.environ.items() if k != PASSWORD_ENV}
    z = d.zenoh
    if z.users and z.component_user:
        env[PASSWORD_ENV] = z.users[z.component_user]
    return env
