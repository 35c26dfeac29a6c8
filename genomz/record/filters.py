"""Which ports a recording verb takes: ``comp/port`` on the command line, as everywhere else.

``genomz replay --topics`` takes globs (``demo/Mobile``, ``demo/*``, ``*/Mobile``) matched
against each channel's names: ``comp/port`` for a port, and, as before, its key without the
namespace (``demo/port/Mobile``, ``demo/trace/GotoPosition``, ``@clock``) and its whole key.
``genomz record`` takes ``comp/port`` (``*`` within a name too: ``demo/*``, ``*/Mobile``) or
``comp/port/P`` / ``comp/trace/S``, all within the namespace, checked against the live
interfaces at start; and, as before, key expressions that start with the namespace (or with
none of those forms), unchecked. A filter that selects nothing is a :class:`FilterError`.

Of the recorded requests ``genomz replay --requests`` selects, those to a standard service
(``kill``, ``abort_activity``, ``connect_port``: what stops or rewires a component) are held
unless ``--requests-include`` names the service (``kill``, or ``demo.kill``) exactly: a glob
never includes one (:func:`request_held`).
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass
from typing import Iterable, Sequence

from genomz.excerpt import excerpt
from genomz.interface import Interface
from genomz.model import STANDARD_SERVICES
from genomz.record.layout import KeyInfo, KeyKind, classify_key, remap_ns
from genomz.suggest import closest

__all__ = ["FilterError", "RecordFilter", "record_filter", "check_record_filters", "channel_matches",
           "replayed_kind", "check_replay_topics", "left_out_why", "is_name", "is_namespace", "request_held", "check_requests_include"]

_NAMES_SHOWN = 8
"""How many of the names a filter could have matched its error lists."""


class FilterError(ValueError):
    """A filter that selects nothing, or is no filter: what and why, in one line."""


# -- replay --------------------------------------------------------------------------------------
def _channel_names(info: KeyInfo, from_ns: str) -> tuple[str, ...]:
    """What a ``--topics`` glob may call a channel."""
    short = remap_ns(info.key, from_ns, "").removeprefix("/")
    if info.kind is KeyKind.PORT:
        return info.key, short, f"{info.component}/{info.name}"
    return info.key, short


def _shown_name(info: KeyInfo, from_ns: str) -> str:
    return f"{info.component}/{info.name}" if info.kind is KeyKind.PORT else _channel_names(info, from_ns)[1]


def channel_matches(info: KeyInfo, from_ns: str, globs: Sequence[str]) -> bool:
    """Whether one of ``globs`` names the channel (no globs: every channel)."""
    if not globs:
        return True
    names = _channel_names(info, from_ns)
    return any(fnmatch.fnmatchcase(name, g) for g in globs for name in names)


def replayed_kind(info: KeyInfo, clock: bool, requests: bool) -> bool:
    """Whether replay sends channels of this kind: the clock with ``clock``, traces (as
    requests) with ``requests``, the others always."""
    if info.kind is KeyKind.CLOCK:
        return clock
    if info.kind is KeyKind.TRACE:
        return requests
    return True


def check_replay_topics(globs: Sequence[str], topics: Iterable[str], from_ns: str, *, clock: bool,
                        requests: bool, include: Sequence[str] = ()) -> None:
    """:class:`FilterError` naming the first glob that selects no channel the replay sends
    (a standard service's requests, held unless ``include`` names it, are not sent)."""
    infos = [classify_key(t) for t in topics]
    for glob in globs:
        matched = [i for i in infos if channel_matches(i, from_ns, [glob])]
        if not matched:
            names = sorted({_shown_name(i, from_ns) for i in infos})
            hint = closest(glob, names)
            raise FilterError(f"--topics {excerpt(glob)}: matches no channel of the recording"
                              + (f" (did you mean {hint}?)" if hint else "") + f"; it holds {_some(names)}")
        if not any(replayed_kind(i, clock, requests) for i in matched):
            flag = "--clock" if matched[0].kind is KeyKind.CLOCK else "--requests"
            raise FilterError(f"--topics {excerpt(glob)}: matches only {_shown_name(matched[0], from_ns)}"
                              f"{' and more' if len(matched) > 1 else ''}, replayed with {flag} only")
        if all(i.kind is KeyKind.TRACE and request_held(i, include) for i in matched):
            raise FilterError(f"--topics {excerpt(glob)}: matches only {_shown_name(matched[0], from_ns)}"
                              f"{' and more' if len(matched) > 1 else ''}: {request_held(matched[0], include)}")


def left_out_why(info: KeyInfo, from_ns: str) -> str | None:
    """Why a replay leaves a channel out whatever the filters, None if it does not: a key that
    is not a plain one (a wildcard would reach every key it matches), or one outside the
    recorded namespace ``from_ns`` (it would go there, not where the replay goes)."""
    chunks = info.key.split("/")
    if not all(chunks) or any(set(c) & set("*$?#") for c in chunks):
        return "not a plain key (a wildcard would reach every key it matches)"
    if from_ns and not info.key.startswith(from_ns + "/"):
        return f"outside the recorded namespace {excerpt(from_ns)} (it would go there)"
    return None


def is_name(name: object) -> bool:
    """A genomz name (letters, digits, ``_``; not a digit first): safe in a key."""
    return isinstance(name, str) and bool(name) and name.replace("_", "a").isalnum() \
        and name.isascii() and not name[0].isdigit()


def is_namespace(ns: object) -> bool:
    """A namespace of plain chunks (no wildcard, no ``@``): safe as a key's start."""
    return isinstance(ns, str) and all(c and c[0] != "@" and not set(c) & set("*$?#") for c in ns.split("/"))


def _names_service(given: str, info: KeyInfo) -> bool:
    return given in (info.name, f"{info.component}.{info.name}")


def request_held(info: KeyInfo, include: Sequence[str]) -> str | None:
    """Why a replay does not re-issue the recorded requests of trace channel ``info``, None if
    it does: a name that is not a genomz name (a key with wildcards would reach every service
    it matches), or a standard service that ``include`` does not name."""
    if not (is_name(info.component) and is_name(info.name) and (not info.ns or is_namespace(info.ns))):
        return f"{excerpt(info.key)} is not a service's key"
    if info.name in STANDARD_SERVICES and not any(_names_service(given, info) for given in include):
        return f"a standard service (re-issued only if named: --requests-include {info.name})"
    return None


def check_requests_include(include: Sequence[str], topics: Iterable[str]) -> None:
    """:class:`FilterError` for a ``--requests-include`` name that names no recorded service."""
    traces = [i for i in map(classify_key, topics) if i.kind is KeyKind.TRACE]
    for given in include:
        if not any(_names_service(given, i) for i in traces):
            names = sorted({i.name for i in traces} | {f"{i.component}.{i.name}" for i in traces})
            hint = closest(given, names)
            held = _some(names) if names else "no request"
            raise FilterError(f"--requests-include {excerpt(given)}: no recorded request to such a service"
                              + (f" (did you mean {hint}?)" if hint else "") + f"; the recording holds {held}")


def _some(names: Sequence[str]) -> str:
    shown = ", ".join(names[:_NAMES_SHOWN])
    return (shown + ", …" if len(names) > _NAMES_SHOWN else shown) or "no channel"


# -- record --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RecordFilter:
    """A ``genomz record`` filter: the key expression it subscribes to and, for the forms
    checked at start, the component and the port (or traced service) it names, globs allowed."""

    given: str
    key_expr: str
    component: str | None = None
    """None: a key expression given as such, not checked."""
    member: str = ""
    kind: KeyKind = KeyKind.PORT


def record_filter(text: str, ns: str) -> RecordFilter:
    """``text`` as a filter of namespace ``ns`` (:class:`FilterError` if it is none)."""
    chunks = text.split("/")
    if not text or "" in chunks:
        raise FilterError(f"{excerpt(text)}: not a filter (give comp/port, comp/*, */port, or a key expression)")
    named = None
    if not text.startswith(ns + "/") and not any(c.startswith("@") or "**" in c for c in chunks):
        if len(chunks) == 2:
            named = chunks[0], KeyKind.PORT, chunks[1]
        elif len(chunks) == 3 and chunks[1] in (KeyKind.PORT.value, KeyKind.TRACE.value):
            named = chunks[0], KeyKind(chunks[1]), chunks[2]
    if named is None:
        return RecordFilter(text, _key_expr(text))
    comp, kind, member = named
    return RecordFilter(text, _key_expr(f"{ns}/{comp}/{kind.value}/{member}"), comp, member, kind)


def _key_expr(text: str) -> str:
    """``text`` as a zenoh key expression: a ``*`` within a chunk becomes zenoh's ``$*``."""
    import zenoh

    chunks = [c if c in ("*", "**") or "$*" in c else c.replace("*", "$*") for c in text.split("/")]
    key = "/".join(chunks)
    try:
        zenoh.KeyExpr(key)
    except zenoh.ZError:
        raise FilterError(f"{excerpt(text)}: not a key expression") from None
    return key


def check_record_filters(filters: Sequence[RecordFilter], interfaces: dict[str, Interface], ns: str,
                         wait: bool) -> list[str]:
    """Check the named forms against the live components' ``interfaces`` (by name):
    :class:`FilterError` for a component that lacks the port, or for a component not alive
    (unless ``wait``: then a note saying it is recorded once it starts, among those returned)."""
    notes = []
    for f in filters:
        if f.component is None:
            continue
        comps = sorted(c for c in interfaces if fnmatch.fnmatchcase(c, f.component))
        if not comps:
            what = f"no component {f.component!r}" if "*" not in f.component else "no component"
            if wait:
                notes.append(f"{f.given}: {what} alive yet in namespace {ns!r}: recorded once it starts")
                continue
            raise FilterError(f"{f.given}: {what} alive in namespace {ns!r} (not running, or access denied; "
                              f"--wait records it once it starts)")
        members = sorted({m for c in comps for m in _members(interfaces[c], f.kind)})
        if not any(fnmatch.fnmatchcase(m, f.member) for m in members):
            raise FilterError(f"{f.given}: {_lacks(f, members)}")
    return notes


def _lacks(f: RecordFilter, members: Sequence[str]) -> str:
    """What the components ``f`` names lack, with the closest of their ``members``."""
    assert f.component is not None
    what, a = ("out port", "an") if f.kind is KeyKind.PORT else ("service", "a")
    hint = closest(f.member, members)
    if "*" in f.component:
        return f"no live component has {a} {what} {f.member!r}" + (f" (did you mean */{hint}?)" if hint else "")
    return f"{f.component} has no {what} {f.member!r}" + (f" (did you mean {f.component}/{hint}?)" if hint else "")


def _members(interface: Interface, kind: KeyKind) -> list[str]:
    """The out ports (what is published) or the services of an interface."""
    return [e.name for e in (interface.out_ports() if kind is KeyKind.PORT else interface.services)]
