"""Completion in ``genomz shell``, from the live interfaces: verbs, components, services,
ports, argument names and activity ids."""

from __future__ import annotations

import threading
import time
from typing import Iterator

from prompt_toolkit.completion import CompleteEvent, Completer, Completion
from prompt_toolkit.document import Document

from genomz.client import Client, NoAnswer, PortReader
from genomz.interface import Interface, InterfaceError
from genomz.model import STATE_PORT

__all__ = ["InterfaceCache", "LiveCompleter"]

CACHE_TTL_S = 3.0
"""How long the completer trusts what it learnt of the live components."""
LOOKUP_TIMEOUT_S = 0.5


class InterfaceCache:
    """What completion knows of the live components, refreshed after :data:`CACHE_TTL_S`."""

    def __init__(self, client: Client):
        self._client = client
        self._lock = threading.Lock()
        self._names: tuple[float, list[str]] = (0.0, [])
        self._interfaces: dict[str, tuple[float, Interface]] = {}

    def components(self) -> list[str]:
        with self._lock:
            t, names = self._names
        if time.monotonic() - t > CACHE_TTL_S:
            names = self._client.components(timeout_s=LOOKUP_TIMEOUT_S)
            with self._lock:
                self._names = (time.monotonic(), names)
        return names

    def interface(self, name: str) -> Interface | None:
        with self._lock:
            t, iface = self._interfaces.get(name, (0.0, None))
        if iface is None or time.monotonic() - t > CACHE_TTL_S:
            try:
                iface = self._client.interface(name, timeout=LOOKUP_TIMEOUT_S)
            except (NoAnswer, InterfaceError):
                return None
            with self._lock:
                self._interfaces[name] = (time.monotonic(), iface)
        return iface

    def running(self, name: str) -> list[dict]:
        """The activities ``name`` runs now (from its state port)."""
        sample = PortReader(self._client, name, STATE_PORT.name).read(timeout=LOOKUP_TIMEOUT_S)
        return list(sample.value.get("activities", [])) if sample is not None else []


class LiveCompleter(Completer):
    """Completes from the live interfaces: the verb (or ``COMP.SERVICE``), then what the verb
    takes: ``COMP.SERVICE`` and input names for ``call``, ``COMP/PORT`` for ``echo``/``hz``/``bw``/``pub``,
    ``COMP ID`` for ``abort``; options after ``-``."""

    def __init__(self, cache: InterfaceCache, options: dict[str, list[str]]):
        self._cache = cache
        self._options = options

    def get_completions(self, document: Document, complete_event: CompleteEvent) -> Iterator[Completion]:
        text = document.text_before_cursor
        words = text.split()
        word = "" if not words or text[-1].isspace() else words[-1]
        before = words[:-1] if word else words
        for candidate in self._candidates(before, word):
            if candidate.startswith(word):
                yield Completion(candidate, start_position=-len(word))

    def _candidates(self, before: list[str], word: str) -> list[str]:
        if not before:
            return sorted(self._options) + self._services()
        verb = before[0] if before[0] in self._options else "call"
        rest = before[1:] if before[0] in self._options else before
        if word.startswith("-"):
            return self._options.get(verb, [])
        if verb in ("call", "doc") and not rest:
            return self._services() + (self._cache.components() + self._ports() if verb == "doc" else [])
        if verb in ("echo", "hz", "bw", "pub") and not rest:
            return self._ports()
        if verb == "abort":
            return self._cache.components() if not rest else self._activity_ids(rest[0])
        if verb == "call" and rest:
            return self._input_names(rest[0], rest[1:])
        return []

    def _services(self) -> list[str]:
        return [f"{c}.{s.name}" for c, iface in self._interfaces() for s in iface.services]

    def _ports(self) -> list[str]:
        return [f"{c}/{p.name}" for c, iface in self._interfaces() for p in iface.ports]

    def _interfaces(self) -> list[tuple[str, Interface]]:
        found = ((c, self._cache.interface(c)) for c in self._cache.components())
        return [(c, iface) for c, iface in found if iface is not None]

    def _input_names(self, target: str, given: list[str]) -> list[str]:
        comp, _, service = target.partition(".")
        iface = self._cache.interface(comp) if service else None
        decl = iface.service(service) if iface is not None else None
        if decl is None:
            return []
        used = {g.split("=", 1)[0] for g in given}
        return [f"{n}=" for n in decl.input_names() if n not in used]

    def _activity_ids(self, comp: str) -> list[str]:
        return [str(a["id"]) for a in self._cache.running(comp)]
