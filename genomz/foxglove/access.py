"""Who may do what through the Foxglove server (docs/architecture.md, "Foxglove", "Rights"):
the origins a browser may connect from, the rights a credential gives, the services served at
all, and which addresses count as this machine only. Pure policy: :mod:`genomz.foxglove.door`
applies it to each connection."""

from __future__ import annotations

import hmac
import ipaddress
import json
import re
import secrets
import stat
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

__all__ = ["Access", "ServicePolicy", "AccessError", "Rights", "read_rights", "READ", "CALL", "ALL_RIGHTS", "FOXGLOVE_ORIGINS",
           "DEFAULT_DENIED", "is_loopback", "read_tokens", "new_token", "token_of_request", "SERVICE_ENTRY"]

READ, CALL = "read", "call"
ALL_RIGHTS = frozenset({READ, CALL})
FOXGLOVE_ORIGINS = ("https://app.foxglove.dev", "https://studio.foxglove.dev", "file://", "null")
"""The Foxglove web app's origins (its old name too), and the desktop app's (an Electron page
loaded from a file: ``file://``, or the opaque ``null``). A native client sends no Origin at
all; another app (a self-hosted one) is added with ``[foxglove] origins``."""
DEFAULT_DENIED = ("kill", "connect_port")
"""Services that stop or rewire a component: not served unless the deployment allows them."""
SERVICE_ENTRY = re.compile(r"([A-Za-z_][A-Za-z0-9_\-]*/)?[A-Za-z_][A-Za-z0-9_\-]*")
"""An entry of ``[foxglove] services`` lists: ``SERVICE`` (of every component) or ``COMPONENT/SERVICE``."""


class AccessError(ValueError):
    """A token file that cannot be used (unreadable, readable by others, malformed)."""


def is_loopback(host: str) -> bool:
    """Whether listening on ``host`` reaches this machine only (``localhost``, 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve anywhere
        return False


@dataclass(frozen=True)
class ServicePolicy:
    """Which services are served at all, whoever asks: those of :data:`DEFAULT_DENIED` only when
    ``allow`` names them, none that ``deny`` names."""
    allow: tuple[str, ...] = ()
    deny: tuple[str, ...] = ()

    def serves(self, comp: str, service: str) -> bool:
        if _matches(self.deny, comp, service):
            return False
        return service not in DEFAULT_DENIED or _matches(self.allow, comp, service)


def _matches(entries: tuple[str, ...], comp: str, service: str) -> bool:
    return service in entries or f"{comp}/{service}" in entries


@dataclass(frozen=True)
class Access:
    """What a connection may do. Without an ACL (``acl`` None) every client may read and call.
    With one, a client's token names a user of the ACL and gives that user's rights; a client
    without a token gets ``anonymous`` (at most ``read``); a wrong token gets nothing."""
    acl: dict[str, frozenset[str]] | None = None
    tokens: dict[str, str] = field(default_factory=dict)
    """token -> user."""
    anonymous: frozenset[str] = frozenset()
    origins: tuple[str, ...] = ()
    """Origins allowed besides :data:`FOXGLOVE_ORIGINS`."""

    def origin_allowed(self, origin: str | None) -> bool:
        allowed = FOXGLOVE_ORIGINS + self.origins
        return origin is None or origin in allowed or origin.rstrip("/") in allowed

    def rights(self, token: str | None) -> tuple[str | None, frozenset[str]] | None:
        """``(user, rights)`` of a client that gave ``token`` (None: none given); None for a
        token that is not one of ours."""
        if self.acl is None:
            return None, ALL_RIGHTS
        if token is None:
            return None, self.anonymous
        user = next((u for t, u in self.tokens.items() if hmac.compare_digest(t.encode(), token.encode())), None)
        if user is None:
            return None
        return user, self.acl.get(user, frozenset()) & ALL_RIGHTS

    def may_call_at_all(self) -> bool:
        """Whether any client could call: the server's own zenoh account needs ``call`` then."""
        if self.acl is None:
            return True
        return CALL in self.anonymous or any(CALL in self.acl.get(u, ()) for u in self.tokens.values())


def token_of_request(path: str, authorization: str | None) -> str | None:
    """The token a client gave: ``?token=...`` in the URL (what the Foxglove app can carry), or
    an ``Authorization: Bearer ...`` header."""
    if authorization and authorization.lower().startswith("bearer "):
        return authorization[7:].strip()
    values = parse_qs(urlsplit(path).query).get("token")
    return values[0] if values else None


def new_token() -> str:
    return secrets.token_urlsafe(24)


def _owners_text(path: Path, what: str) -> str:
    try:
        mode = path.stat().st_mode
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise AccessError(f"{what} {path}: {getattr(e, 'strerror', None) or e}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise AccessError(f"{what} {path}: readable by others (mode {stat.S_IMODE(mode):o}); chmod 600 it")
    return text


def read_tokens(path: Path) -> dict[str, str]:
    """``token -> user`` from a file of ``USER TOKEN`` lines, which only its owner may read."""
    text = _owners_text(path, "token file")
    tokens: dict[str, str] = {}
    for number, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) != 2:
            raise AccessError(f"token file {path}, line {number}: expected USER TOKEN")
        tokens[parts[1]] = parts[0]
    return tokens


@dataclass(frozen=True)
class Rights:
    """What the launcher decided (its deployment with the ``--set`` overrides), for its server:
    the ACL (None: none), the anonymous rights, the origins and the services served."""
    acl: dict[str, frozenset[str]] | None
    anonymous: frozenset[str]
    origins: tuple[str, ...]
    policy: ServicePolicy

    def document(self) -> str:
        return json.dumps({"acl": None if self.acl is None else {u: sorted(r) for u, r in self.acl.items()},
                           "anonymous": sorted(self.anonymous), "origins": list(self.origins),
                           "allow": list(self.policy.allow), "deny": list(self.policy.deny)})


def read_rights(path: Path) -> Rights:
    """A :meth:`Rights.document` file, which only its owner may read."""
    try:
        raw = json.loads(_owners_text(path, "rights file"))
        acl = raw["acl"]
        rights = Rights(None if acl is None else {str(u): frozenset(map(str, r)) for u, r in acl.items()},
                        frozenset(map(str, raw["anonymous"])) & {READ}, tuple(map(str, raw["origins"])),
                        ServicePolicy(tuple(map(str, raw["allow"])), tuple(map(str, raw["deny"]))))
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise AccessError(f"rights file {path}: not a rights document ({type(e).__name__})") from None
    return rights
