"""``genomz replay``: republish a recording with its original timing.

The schedule is absolute: message ``i`` goes out at ``t_start + (log_i - log_0) / rate`` on the
monotonic clock, ``log_0`` the first message of the recording (after ``start_offset_s``), so
errors never accumulate. The sender sleeps until just before each deadline, then spins. It
reads the file itself, one message at a time, ahead of time and only while the next deadline
is far enough (a reader thread would take the GIL at the wrong moments: decompressing a chunk
holds it). Port data (and undeclared keys) are republished byte for byte; the clock only with
``clock``; recorded requests (trace channels) only with ``requests``, and then re-issued in
order, on their own thread, never to a live component (:mod:`genomz.record.reissue`).

While it runs, the replay also serves what the tools need to see the recorded components as
live ones (:mod:`genomz.record.served`): their liveliness, interfaces and ports' last samples,
and for their services a refusal; not the components it re-issues requests to. It refuses to
start (:class:`ReplayRefused`) into a namespace where a component whose channels it sends (its
ports, or requests to it) is alive, on a ``--topics`` filter that selects nothing
(:mod:`genomz.record.filters`), or from an offset past the recording's end.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

import zenoh

from genomz.client import Client
from genomz.excerpt import excerpt
from genomz.record.filters import (
    FilterError, channel_matches, check_replay_topics, check_requests_include, is_name, is_namespace, left_out_why,
    replayed_kind,
)
from genomz.record.layout import KeyInfo, KeyKind, classify_key, remap_ns
from genomz.record.reader import (
    RecordedMessage, RecordingContents, RecordingDamaged, RecordingReader, recorded_ns, recording_contents,
    time_range_ns,
)
from genomz.record.reissue import RequestCounts, Requester, RequestReport, is_request, request_targets
from genomz.record.served import AliveWatch, ServedComponents, ServedPort, recorded_interfaces, served_ns
from genomz.transport import ZenohSettings

__all__ = ["ReplayOptions", "ReplayStats", "ReplayRefused", "replay"]

SPIN_MIN_S, SPIN_MAX_S = 0.002, 0.005
"""Bounds of how long before a deadline the sender stops sleeping and spins (see _Waiter)."""
SPIN_DECAY = 0.98
"""Per wait, how much of the spin margin a sleep that woke on time lets go."""
LEAD_S = 0.05
"""Delay between the end of the first read-ahead and the first message."""
READ_AHEAD = 10_000
"""Messages read ahead of the sender, at most."""
PREFILL_S = 0.05
"""How long reading ahead may take before the first message (a file read again and again for
a short loop never ends)."""
READ_SLACK_S = 0.002
"""Reading ahead goes on only while the next deadline is this much beyond the spin margin (a
chunk's decompression takes about a millisecond per MiB)."""
LATENESS_KEPT = 100_000
PROGRESS_PERIOD_S = 0.25
ALIVE_CHECK_S = 1.0
"""How long the replay watches, before its first message, for live components of the names
whose channels it is about to send."""


class ReplayRefused(Exception):
    """The replay cannot start: why, in one line (nothing was published)."""


@dataclass
class ReplayOptions:
    rate: float = 1.0
    loop: bool = False
    topics: Sequence[str] = ()
    """Globs on channels: ``comp/port``, or keys with or without the namespace
    (:mod:`genomz.record.filters`); empty: everything."""
    start_offset_s: float = 0.0
    clock: bool = False
    requests: bool = False
    requests_include: Sequence[str] = ()
    """Standard services (``kill``, ``demo.kill``) whose requests are re-issued too (with ``requests``)."""
    ns: str | None = None
    """Namespace to replay into (default: the recorded one)."""
    progress: bool = False
    told: Callable[[RequestReport], None] = lambda report: print(report.line(), file=sys.stderr, flush=True)
    """Where what became of each recorded request (sent, held) is told."""
    say: Callable[[str], None] = lambda text: print(f"genomz replay: {text}", file=sys.stderr, flush=True)
    """Where a channel left out whatever the filters is told, once."""
    started: Callable[[list[str], list[str]], None] = lambda served, commanded: None
    """Called once the checks passed, with the components served and those requests may be sent
    to (``ns/comp``), before the first message."""


@dataclass
class ReplayStats:
    published: int = 0
    requests: RequestCounts = field(default_factory=RequestCounts)
    loops: int = 0
    lateness_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENESS_KEPT))
    """Per message sent (the last LATENESS_KEPT), how late it went out against its deadline."""
    damage: RecordingDamaged | None = None
    """Where the file is damaged: the replay stopped there."""
    left_out: dict[str, str] = field(default_factory=dict)
    """Channels left out whatever the filters (:func:`genomz.record.filters.left_out_why`), and why."""

    def lateness_quantile_s(self, q: float) -> float:
        if not self.lateness_s:
            return 0.0
        ordered = sorted(self.lateness_s)
        return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


@dataclass(frozen=True)
class _Item:
    offset_ns: int
    """Time after the replay's start (at rate 1) when this goes out."""
    data: bytes
    info: KeyInfo
    loop: int
    publisher: ServedPort | None
    """Declared ahead of time; None for a request."""


def replay(path: str | os.PathLike[str], options: ReplayOptions = ReplayOptions(), *,
           settings: ZenohSettings | None = None, stop: threading.Event | None = None) -> ReplayStats:
    """Replay ``path`` until its end (forever with ``loop``) or until ``stop`` is set, serving
    the recorded components meanwhile. :class:`ReplayRefused` before anything is published if
    it cannot start."""
    if options.rate <= 0:
        raise ValueError("rate must be > 0")
    path = os.fspath(path)
    from_ns = recorded_ns(path)
    contents = recording_contents(path)
    _check_selection(path, options, contents, from_ns)
    to_ns = options.ns or from_ns
    targets = request_targets(contents.topics, from_ns, to_ns, options.topics, options.requests_include) \
        if options.requests else set()
    client = Client(to_ns or None, settings)
    watch = served = None
    try:
        watch = _watch_for_live(client, _sent_components(contents, from_ns, to_ns, options), targets)
        served = _serve_components(path, options, contents, from_ns, client, targets)
        options.started(served.names, [f"{ns}/{comp}" for ns, comp in sorted(targets)])
        stats = ReplayStats()
        requester = Requester(client.session, watch, from_ns, to_ns, options.requests_include, stats.requests,
                              options.told)
        return _replay_served(path, options, client, served, requester, stats, stop or threading.Event())
    finally:
        if served is not None:
            served.close()
        if watch is not None:
            watch.close()
        client.close()


def _replay_served(path: str, options: ReplayOptions, client: Client, served: ServedComponents,
                   requester: Requester, stats: ReplayStats, stop: threading.Event) -> ReplayStats:
    """The replay proper; at its end, the components are withdrawn before their ports."""
    schedule = _Schedule(path, options, client.session, stats.left_out)
    progress = _Progress(path, options) if options.progress else None
    try:
        _send_all(schedule, options.rate, _Waiter(stop), requester, stats, progress)
        stats.damage = schedule.damage
    finally:
        served.close()
        schedule.close()
        requester.close()
        if progress:
            progress.finish()
    return stats


def _check_selection(path: str, options: ReplayOptions, contents: RecordingContents, from_ns: str) -> None:
    """:class:`ReplayRefused` for a filter that selects nothing, or an offset past the end."""
    if options.ns is not None and not is_namespace(options.ns):
        raise ReplayRefused(f"--ns {excerpt(options.ns)}: not a namespace (chunks without wildcards, none empty)")
    if options.requests_include and not options.requests:
        raise ReplayRefused("--requests-include names requests to re-issue: give --requests too")
    try:
        check_replay_topics(options.topics, contents.topics, from_ns, clock=options.clock, requests=options.requests,
                            include=options.requests_include)
        check_requests_include(options.requests_include, contents.topics)
    except FilterError as e:
        raise ReplayRefused(str(e)) from None
    if options.start_offset_s < 0:
        raise ReplayRefused(f"--start-offset {options.start_offset_s:g}: must be >= 0")
    try:
        span = time_range_ns(path)
    except RecordingDamaged:
        return  # the replay says where, once it gets there
    lasts_s = (span[1] - span[0]) / 1e9 if span else 0.0
    if options.start_offset_s > lasts_s:
        raise ReplayRefused(f"--start-offset {options.start_offset_s:g} s: past the end "
                            f"(the recording lasts {lasts_s:.3f} s)")


def _sent_components(contents: RecordingContents, from_ns: str, to_ns: str,
                     options: ReplayOptions) -> set[tuple[str, str]]:
    """The components (``(ns, comp)`` in ``to_ns``) whose ports the replay sends."""
    return {(served_ns(i.ns, from_ns, to_ns), i.component) for i in map(classify_key, contents.topics)
            if i.kind is KeyKind.PORT and is_name(i.component) and channel_matches(i, from_ns, options.topics)
            and is_namespace(served_ns(i.ns, from_ns, to_ns))}


def _watch_for_live(client: Client, sent: set[tuple[str, str]], targets: set[tuple[str, str]]) -> AliveWatch:
    """A watch on the liveliness of the components whose ports are ``sent`` and of the
    ``targets`` of requests, once it saw none of them alive for ALIVE_CHECK_S (a fresh session
    learns of the others' tokens over a while); else :class:`ReplayRefused`."""
    watch = AliveWatch(client.session, sent | targets)
    time.sleep(ALIVE_CHECK_S if sent | targets else 0.0)
    alive = watch.alive()
    if alive:
        watch.close()
        commanded = {f"{ns}/{comp}" for ns, comp in targets} & set(alive)
        why = "a replay never commands a live component" if commanded else \
            f"a replay would pose as {'it' if len(alive) == 1 else 'them'}"
        raise ReplayRefused(f"{', '.join(alive)} {'is' if len(alive) == 1 else 'are'} alive: {why} "
                            f"(replay into another --ns)")
    return watch


def _serve_components(path: str, options: ReplayOptions, contents: RecordingContents, from_ns: str,
                      client: Client, targets: set[tuple[str, str]]) -> ServedComponents:
    """The recorded components whose ports the replay sends, served in the client's namespace,
    but for the ``targets`` of its requests."""
    replayed = {(i.ns, i.component) for i in map(classify_key, contents.topics)
                if i.kind is KeyKind.PORT and channel_matches(i, from_ns, options.topics)}
    to_ns = options.ns or from_ns
    interfaces = [i for i in recorded_interfaces(contents.metadata) if (i.ns, i.component) in replayed
                  and (served_ns(i.ns, from_ns, to_ns), i.component) not in targets]
    return ServedComponents(client.session, interfaces, from_ns, to_ns, path)


def _send_all(schedule: "_Schedule", rate: float, waiter: "_Waiter", requester: Requester,
              stats: ReplayStats, progress: "_Progress | None") -> None:
    prefill_until_s = time.perf_counter() + PREFILL_S
    schedule.read_ahead(lambda: time.perf_counter() < prefill_until_s)
    start_s = time.perf_counter() + LEAD_S
    while (item := schedule.next()) is not None:
        deadline_s = start_s + item.offset_ns / 1e9 / rate
        schedule.read_ahead(lambda: deadline_s - time.perf_counter() > waiter.margin_s + READ_SLACK_S)
        if not waiter.wait_until(deadline_s):
            return
        if item.publisher is None:
            requester.submit(item.info, item.data, item.offset_ns / 1e9)
        else:
            item.publisher.put(item.data)
            stats.published += 1
        stats.lateness_s.append(time.perf_counter() - deadline_s)
        stats.loops = item.loop + 1
        if progress:
            progress.show(time.perf_counter() - start_s, stats)


class _Waiter:
    """Waits until a deadline: sleeps, then spins for a margin that follows how late sleeps
    wake up (on a busy or virtual machine, now and then by 2 ms or more): it jumps to twice a
    late wake-up and decays slowly, within [SPIN_MIN_S, SPIN_MAX_S]."""

    def __init__(self, stop: threading.Event):
        self._stop = stop
        self.margin_s = SPIN_MIN_S

    def wait_until(self, deadline_s: float) -> bool:
        """False if stopped meanwhile."""
        sleep_s = deadline_s - time.perf_counter() - self.margin_s
        if sleep_s > 0:
            woke_at_s = time.perf_counter() + sleep_s
            if self._stop.wait(sleep_s):
                return False
            self._follow(time.perf_counter() - woke_at_s)
        while time.perf_counter() < deadline_s:
            pass
        return not self._stop.is_set()

    def _follow(self, oversleep_s: float) -> None:
        wanted_s = 2 * oversleep_s
        self.margin_s = min(SPIN_MAX_S, max(SPIN_MIN_S, wanted_s, self.margin_s * SPIN_DECAY))


# -- reading ahead ---------------------------------------------------------------------------
class _Schedule:
    """The items to send, in order, for every loop: read from the file on demand, and ahead
    of time by :meth:`read_ahead`. Each key's publisher is declared when its first item is read
    (a declaration takes time)."""

    def __init__(self, path: str, options: ReplayOptions, session: zenoh.Session, left_out: dict[str, str]):
        self.path = path
        self._left_out = left_out
        self.options = options
        self._session = session
        self._from_ns = recorded_ns(path)
        self._publishers: dict[str, ServedPort] = {}
        self._wanted: dict[int, bool] = {}
        """Per channel id, whether its messages are replayed (filters cost more than a look-up)."""
        self._ahead: deque[_Item] = deque()
        self._items = self._all_loops()
        self._exhausted = False
        self.damage: RecordingDamaged | None = None
        """The file's damage, once reading reached it (nothing is read beyond)."""

    def next(self) -> _Item | None:
        if not self._ahead:
            self.read_ahead(lambda: not self._ahead)
        return self._ahead.popleft() if self._ahead else None

    def read_ahead(self, while_: Callable[[], bool]) -> None:
        """Read items while ``while_()`` holds, up to READ_AHEAD of them."""
        while not self._exhausted and len(self._ahead) < READ_AHEAD and while_():
            try:
                item = next(self._items, None)
            except RecordingDamaged as e:
                self.damage, item = e, None
            if item is None:
                self._exhausted = True
            else:
                self._ahead.append(item)

    def close(self) -> None:
        for p in self._publishers.values():
            p.close()

    def _all_loops(self) -> Iterator[_Item]:
        base_ns, loop = 0, 0
        while True:
            span_ns, sent = 0, 0
            for item in self._loop_items(base_ns, loop):
                yield item
                span_ns, sent = item.offset_ns - base_ns, sent + 1
            if not self.options.loop or sent == 0:
                return
            base_ns += span_ns + (span_ns // max(1, sent - 1))  # a mean interval between loops
            loop += 1

    def _loop_items(self, base_ns: int, loop: int) -> Iterator[_Item]:
        start_ns: int | None = None
        for m in RecordingReader(self.path).messages():
            if start_ns is None:
                start_ns = m.message.log_time + round(self.options.start_offset_s * 1e9)
            if m.message.log_time < start_ns or not self._is_wanted(m):
                continue
            if m.info.kind is KeyKind.TRACE and not is_request(m.message.data):
                continue
            publisher = None if m.info.kind is KeyKind.TRACE else self._publisher(m.info)
            yield _Item(base_ns + m.message.log_time - start_ns, m.message.data, m.info, loop, publisher)

    def _is_wanted(self, m: RecordedMessage) -> bool:
        wanted = self._wanted.get(m.channel.id)
        if wanted is None:
            why = left_out_why(m.info, self._from_ns)
            if why is not None:
                self._left_out[m.topic] = why
                self.options.say(f"left out {excerpt(m.topic)}: {why}")
            wanted = self._wanted[m.channel.id] = why is None and _wanted(m, self._from_ns, self.options)
        return wanted

    def _publisher(self, info: KeyInfo) -> ServedPort:
        key = remap_ns(info.key, self._from_ns, self.options.ns) if self.options.ns else info.key
        if key not in self._publishers:
            self._publishers[key] = ServedPort(self._session, key, info.kind is KeyKind.PORT)
        return self._publishers[key]


def _wanted(m: RecordedMessage, from_ns: str, options: ReplayOptions) -> bool:
    return replayed_kind(m.info, options.clock, options.requests) and channel_matches(m.info, from_ns, options.topics)


# -- progress bar ----------------------------------------------------------------------------
class _Progress:
    WIDTH = 30

    def __init__(self, path: str | os.PathLike[str], options: ReplayOptions):
        try:
            span = time_range_ns(path)
        except RecordingDamaged:
            span = None  # the replay says so when it gets there
        recorded_s = (span[1] - span[0]) / 1e9 if span else 0.0
        self._total_s = max(0.0, recorded_s - options.start_offset_s) / options.rate
        self._loop = options.loop
        self._shown_at_s = 0.0

    def show(self, elapsed_s: float, stats: ReplayStats) -> None:
        if elapsed_s - self._shown_at_s < PROGRESS_PERIOD_S:
            return
        self._shown_at_s = elapsed_s
        in_loop_s = elapsed_s % self._total_s if self._loop and self._total_s else elapsed_s
        done = min(1.0, in_loop_s / self._total_s) if self._total_s else 1.0
        bar = "#" * int(done * self.WIDTH)
        loop = f"  loop {stats.loops}" if self._loop else ""
        sys.stderr.write(f"\r[{bar:<{self.WIDTH}}] {in_loop_s:6.1f}/{self._total_s:.1f} s  "
                         f"{stats.published} msgs{loop}")
        sys.stderr.flush()

    def finish(self) -> None:
        sys.stderr.write("\n")
