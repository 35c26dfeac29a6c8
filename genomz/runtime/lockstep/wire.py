"""The lockstep's wire format: ticks and reports as the master and the participants send them.

Both sides encode and check their messages here, so that neither imports the other. A tick is a
sample ``[t_s, tick, {"tick", "t_s", "seqs"}]`` (on the clock link also ``"samples"``, and ``"part"``
datagrams before it when the samples are many); a report is ``{"tick", "seqs"}`` with, when
known, ``"next_s"`` (on the link also ``"comp"`` and ``"samples"``). Whatever comes in is checked
as samples are: seqs 64-bit integers, a tick's time finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from genomz.runtime.ports import is_seq
from genomz.transport import clock_key, pack_sample
from genomz.types import decode, encode

__all__ = ["CENSUS_TICK", "TICK_PART_BYTES", "Report", "Tick", "done_key", "checked_seqs", "checked_samples",
           "tick_message", "tick_datagrams", "report_message", "parsed_report", "parsed_tick"]

CENSUS_TICK = -1
"""The tick the master publishes before tick 0: participants answer with their out seqs."""
TICK_PART_BYTES = 32 * 1024
"""Relayed samples are sent in datagrams of about this size: a sample at most more."""


def done_key(ns: str, comp: str = "*") -> str:
    """Where ``comp`` reports its ticks through Zenoh."""
    return f"{clock_key(ns)}/done/{comp}"


def checked_seqs(value: object) -> dict[str, int]:
    """The ``{port: seq}`` map of a tick or a report, checked (a forged one must not reach the
    ports' comparisons): ``ValueError`` when it is not a map of names to sequence numbers."""
    if not isinstance(value, dict) or not all(type(k) is str and is_seq(s) for k, s in value.items()):
        raise ValueError("not a map of names to sequence numbers")
    return value


def checked_samples(value: object) -> dict[str, bytes]:
    """The ``{port: sample bytes}`` map of a tick or a report, checked, or ``ValueError``."""
    if not isinstance(value, dict) or not all(type(k) is str and type(d) is bytes for k, d in value.items()):
        raise ValueError("not a map of names to sample bytes")
    return value


def tick_message(tick: int, t_s: float, seqs: dict[str, int]) -> tuple[dict, bytes]:
    """Tick ``tick`` at ``t_s`` with the seqs reached before it: its body, and the sample published."""
    body = {"tick": tick, "t_s": t_s, "seqs": seqs}
    return body, pack_sample(t_s, tick, body)


def tick_datagrams(t_s: float, tick: int, body: dict, samples: dict[str, bytes]) -> list[bytes]:
    """A tick for the link: the tick with ``samples`` (``"COMP/PORT"`` -> sample bytes) under
    ``"samples"``, the samples beyond :data:`TICK_PART_BYTES` in ``"part"`` datagrams before it
    (datagrams from one socket to another keep their order)."""
    parts: list[dict[str, bytes]] = [{}]
    size = 0
    for key, data in samples.items():
        if size > TICK_PART_BYTES:
            parts.append({})
            size = 0
        parts[-1][key] = data
        size += len(key) + len(data)
    head = [pack_sample(t_s, tick, {"tick": tick, "part": True, "samples": part}) for part in parts[:-1]]
    return head + [pack_sample(t_s, tick, {**body, "samples": parts[-1]})]


def report_message(tick: int, seqs: dict[str, int], next_s: float | None, comp: str | None = None,
                   samples: dict[str, bytes] | None = None) -> bytes:
    """A report of ``tick``: ``next_s`` when the participant's next task is due (None: at every
    tick); on the link, ``comp`` who sends it and ``samples`` its out ports wrote during the tick."""
    body: dict[str, object] = {} if comp is None else {"comp": comp}
    body["tick"], body["seqs"] = tick, seqs
    if samples is not None:
        body["samples"] = samples
    if next_s is not None:
        body["next_s"] = next_s
    return encode(body)


@dataclass(frozen=True)
class Report:
    """A report, checked: the tick done, the out seqs reached, the samples relayed, the next due time."""

    tick: int
    seqs: dict[str, int]
    samples: dict[str, bytes]
    next_s: float | None


def parsed_report(body: dict) -> Report | None:
    """The report ``body`` holds, or None when it is not one; a ``next_s`` that is not a finite
    time counts as absent (due at every tick)."""
    try:
        tick, seqs = body["tick"], checked_seqs(body["seqs"])
        samples = checked_samples(body.get("samples") or {})
    except (ValueError, KeyError, TypeError):
        return None
    if not is_seq(tick):
        return None
    next_s = body.get("next_s")
    if type(next_s) is not float or not math.isfinite(next_s):
        next_s = None
    return Report(tick, seqs, samples, next_s)


@dataclass(frozen=True)
class Tick:
    """A clock message, checked: ``tick`` None for a ``"part"`` datagram (samples only)."""

    tick: int | None
    t_s: float
    seqs: dict[str, int]
    samples: dict[str, bytes]


def parsed_tick(data: bytes) -> Tick | None:
    """The tick (or part) the sample ``data`` holds, or None when it is not the master's."""
    try:
        body = decode(data)[2]
        samples = checked_samples(body.get("samples") or {})
        if body.get("part"):
            return Tick(None, 0.0, {}, samples)
        tick, t_s, seqs = body["tick"], body["t_s"], checked_seqs(body.get("seqs") or {})
    except (ValueError, KeyError, TypeError, AttributeError, IndexError):
        return None
    if not is_seq(tick) or type(t_s) is not float or not math.isfinite(t_s):
        return None
    return Tick(tick, t_s, seqs, samples)
