"""The recording verbs: record, merge, info, replay, export, plot. Each body imports what it
uses of :mod:`genomz.record` (and so the MCAP library) itself: the other verbs start without it."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from genomz.cli.console import NS_HELP, Console
from genomz.signals import forward_signals
from genomz.excerpt import excerpt
from genomz.transport import DEFAULT_NS, default_ns

if TYPE_CHECKING:
    from genomz.client import Client
    from genomz.interface import Interface
    from genomz.record.filters import RecordFilter
    from genomz.record.writer import RecordingStats

__all__ = ["add_verbs"]

ALIVE_WAIT_S = 2.0
"""How long ``record`` looks for a component its filters name, to check them."""
INTERFACES_TIMEOUT_S = 2.0
"""How long ``record`` waits for a live component's interface."""
JSON_HELP = "print the result as one JSON object on stdout (errors: one JSON object on stderr)"


def add_verbs(subparsers: argparse._SubParsersAction) -> None:
    """Define record, merge, info, replay, export and plot on the ``genomz`` command's subparsers."""
    _add_record(subparsers)
    _add_merge(subparsers)
    _add_info(subparsers)
    _add_replay(subparsers)
    _add_export(subparsers)


def _add_record(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record a session into an MCAP file (until Ctrl-C)")
    p.add_argument("-o", "--output", required=True, help="the MCAP file to write (not an existing one, unless --force)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--ns", default=argparse.SUPPRESS, help=NS_HELP)
    p.add_argument("--notice-dir", help=argparse.SUPPRESS)  # the launcher's run folder
    p.add_argument("--deployment", metavar="FILE",
                   help="store this deployment file in the recording's metadata")
    p.add_argument("--wait", action="store_true",
                   help="a filter may name a component not alive yet: record it once it starts")
    p.add_argument("--json", action="store_true", help=JSON_HELP + ": the final statistics")
    p.add_argument("filters", nargs="*", metavar="FILTER",
                   help="demo/Mobile, demo/*, */Mobile (also the older demo/port/Mobile; demo/trace/S for "
                        "a service's requests), checked against the live components; key expressions that "
                        "start with the namespace (<ns>/demo/port/Mobile, <ns>/**) as such, unchecked "
                        "(default: <ns>/** and <ns>/@clock)")
    p.set_defaults(func=_record)


def _add_merge(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("merge", help="merge the taps a run left in its folder into an MCAP file")
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run folder (with its *.tap and deployment.toml)")
    p.add_argument("-o", "--output", help="the MCAP file to write (default: the deployment's [record] path there)")
    p.add_argument("--json", action="store_true", help=JSON_HELP)
    p.set_defaults(func=_merge)


def _add_info(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="what a recording holds: duration, channels, rates, gaps, metadata")
    p.add_argument("file")
    p.add_argument("--json", action="store_true", help=JSON_HELP + " (a rate from fewer than 3 messages: null)")
    p.set_defaults(func=_info)


def _add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help="republish a recording with its original timing")
    p.add_argument("file")
    p.add_argument("--ns", default=argparse.SUPPRESS,
                   help=f"namespace to replay into, whatever the recorded one (default $GENOMZ_NS or {DEFAULT_NS})")
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=[], metavar="GLOB",
                   help="only these ports: comp/port, comp/*, */port (the older key forms demo/port/Mobile "
                        "and <ns>/demo/port/Mobile too; demo/trace/S, @clock); each must select something")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of the recording (not past its end)")
    p.add_argument("--clock", action="store_true", help="also publish the recorded <ns>/@clock")
    p.add_argument("--requests", action="store_true",
                   help="re-issue the recorded requests (trace channels), only into a namespace where none of their "
                        "components is alive, never to one that comes alive meanwhile, never to a standard service "
                        "(kill, abort_activity, connect_port) unless named by --requests-include; one line per request")
    p.add_argument("--requests-include", nargs="+", default=[], metavar="SERVICE",
                   help="with --requests, re-issue these standard services' requests too: kill (every component's) "
                        "or demo.kill")
    p.add_argument("--json", action="store_true", help=JSON_HELP + ": the final statistics")
    p.set_defaults(func=_replay)


def _add_export(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="convert a recording for Foxglove: JSON port channels, the robot in 3-D, logs")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True,
                   help="the MCAP file to write (not an existing one, unless --force; never the input)")
    p.add_argument("--force", action="store_true", help="replace an existing output")
    p.add_argument("--time", choices=("clock", "wall"), default=None,
                   help="message times: the samples' clock (default for a lockstep recording: simulated "
                        "time) or the recorded arrival times (wall)")
    p.add_argument("--view", metavar="MODULE", help="the robot view (default: the recorded deployment's "
                                                    "[foxglove] view); none: no /tf, /scene, robot description")
    p.add_argument("--log-dir", metavar="DIR",
                   help="the processes' *.log files to add on /log (default: the recording's folder)")
    p.add_argument("--json", action="store_true", help="print the export's figures as one JSON object")
    p.set_defaults(func=_export)


def _record(args: argparse.Namespace) -> int:
    from genomz.record.filters import FilterError, check_record_filters, record_filter
    from genomz.record.layout import META_DEPLOYMENT
    from genomz.record.output import why_not_write
    from genomz.record.writer import Recorder

    console, ns = args.console, _ns(args)
    refused = why_not_write(args.output, args.force)
    if refused:
        return _fail("record", refused, 2, console)
    try:
        filters = [record_filter(text, ns) for text in args.filters]
        session = None
        if any(f.component is not None for f in filters):
            client = console.client(ns)
            session = client.session
            for note in check_record_filters(filters, _live_interfaces(client, filters), ns, args.wait):
                _say(args, f"genomz record: {note}")
    except FilterError as e:
        return _fail("record", str(e), 2, console)
    stop = _stop_on_signals()
    metadata = {}
    try:
        if args.deployment:
            metadata[META_DEPLOYMENT] = {"path": args.deployment, "text": Path(args.deployment).read_text()}
        recorder = Recorder(args.output, ns=ns, key_exprs=[f.key_expr for f in filters], metadata=metadata,
                            session=session, command=shlex.join(["genomz", *sys.argv[1:]]),
                            overwrite=args.force, notice_dir=args.notice_dir).start()
    except (OSError, UnicodeDecodeError) as e:
        return _fail("record", f"cannot record into {args.output}: {_os_error_text(e)}", 1, console)
    _say(args, f"recording {' '.join(recorder.key_exprs)} into {args.output} (Ctrl-C to stop)")
    while not stop.wait(0.2) and not recorder.stopped_event.is_set():
        pass
    stats = recorder.stop()
    gaps = sum(stats.gaps.values())
    _say(args, f"recorded {stats.total} messages on {len(stats.messages)} channels, {gaps} missing "
               f"(sequence gaps), into {args.output}")
    if args.json:
        console.print(json.dumps({"output": args.output, "key_exprs": recorder.key_exprs, **_stats_json(stats),
                                  "stopped": stats.stopped.line() if stats.stopped else None}))
    if stats.stopped is not None:
        return _fail("record", f"{stats.stopped.line()}; {args.output} keeps what reached the disk", 1, console)
    return 0


def _components(names: list[str]) -> str:
    if not names:
        return "no component"
    return f"{len(names)} component{'s' if len(names) > 1 else ''} ({', '.join(names)})"


def _live_interfaces(client: Client, filters: Sequence[RecordFilter]) -> dict[str, Interface]:
    """The interfaces, by name, of the live components the ``filters`` name (a fresh session
    sees the others' liveliness tokens only after a while: each name is waited for a moment)."""
    from genomz.client import is_alive

    names = set()
    for f in filters:
        if f.component is None:
            continue
        if "*" not in f.component:
            if f.component not in names and is_alive(client.session, client.ns, f.component, ALIVE_WAIT_S):
                names.add(f.component)
            continue
        deadline_s = time.monotonic() + ALIVE_WAIT_S
        while not (found := client.components(timeout_s=0.2)) and time.monotonic() < deadline_s:
            time.sleep(0.1)
        names.update(found)
    return {name: client.interface(name, timeout=INTERFACES_TIMEOUT_S) for name in sorted(names)}


def _stats_json(stats: RecordingStats) -> dict:
    """A recording's figures as JSON."""
    return {"messages": stats.total, "channels": stats.messages, "gaps": stats.gaps,
            "missing": sum(stats.gaps.values())}


def _merge(args: argparse.Namespace) -> int:
    """What ``genomz launch`` does at shutdown, for taps it could not merge (it was killed)."""
    import tomllib

    from genomz.record.layout import META_DEPLOYMENT
    from genomz.record.merge import merge_taps
    from genomz.record.tap import TAP_SUFFIX

    console = args.console
    run_dir = Path(args.run_dir)
    taps = sorted(run_dir.glob(f"*{TAP_SUFFIX}"))
    if not taps:
        return _fail("merge", f"no {TAP_SUFFIX} files in {run_dir}", 2, console)
    deployment_file = run_dir / "deployment.toml"
    try:
        text = deployment_file.read_text() if deployment_file.exists() else ""
        raw = tomllib.loads(text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        return _fail("merge", f"{deployment_file}: not a readable TOML file: {excerpt(str(e), 200)}", 2, console)
    record = raw.get("record") if isinstance(raw.get("record"), dict) else {}
    ns = raw.get("namespace", DEFAULT_NS)  # the deployment's default
    output = Path(args.output) if args.output else run_dir / str(record.get("path", "session.mcap"))
    if os.path.lexists(output):
        return _fail("merge", f"{output} exists: give another --output, or remove it", 2, console)
    metadata = {META_DEPLOYMENT: {"path": str(deployment_file), "text": text}} if text else {}
    topics = record.get("topics", [])
    try:
        stats = merge_taps(taps, output, str(ns), topics if isinstance(topics, list) else [], metadata=metadata,
                           command=shlex.join(["genomz", *sys.argv[1:]]))
    except (OSError, ValueError) as e:
        return _fail("merge", f"cannot merge into {output}: {_os_error_text(e)}", 1, console)
    _say(args, f"merged {stats.total} messages on {len(stats.messages)} channels from {len(taps)} taps "
               f"into {output} (the taps stay)")
    if args.json:
        console.print(json.dumps({"output": str(output), "taps": [str(t) for t in taps], **_stats_json(stats),
                                  "damage": stats.damage}))
    for damage in stats.damage:
        console.error("merge", f"{damage}: merged what came before")
    return 1 if stats.damage else 0


def _info(args: argparse.Namespace) -> int:
    from genomz.record.info import format_summary, summarize

    summary, code = _or_say_why("info", lambda: summarize(args.file), args.console)
    if summary is None:
        return code
    args.console.print(json.dumps(summary.to_json(), indent=2) if args.json else format_summary(summary))
    if summary.damage:
        return _fail("info", f"{summary.damage}; shown: what comes before it", 1, args.console)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from genomz.record.reader import recorded_ns
    from genomz.record.replay import ReplayOptions, ReplayRefused, replay

    console = args.console
    if args.rate <= 0:
        return _fail("replay", "--rate must be > 0", 2, console)
    source_ns, code = _or_say_why("replay", lambda: recorded_ns(args.file), console)
    if source_ns is None:
        return code
    options = ReplayOptions(rate=args.rate, loop=args.loop, topics=args.topics,
                            start_offset_s=args.start_offset, clock=args.clock, requests=args.requests,
                            requests_include=args.requests_include, ns=_ns(args),
                            progress=sys.stderr.isatty() and not args.json,
                            told=lambda report: _say(args, report.line()),
                            say=lambda text: _say(args, f"genomz replay: {text}"),
                            started=lambda served, commanded: _say(args, _replay_started(args, source_ns, served,
                                                                                         commanded)))
    try:
        stats, code = _or_say_why("replay", lambda: replay(args.file, options, stop=_stop_on_signals()), console)
    except ReplayRefused as e:
        return _fail("replay", str(e), 2, console)
    if stats is None:
        return code
    p50_ms, p99_ms = stats.lateness_quantile_s(0.5) * 1e3, stats.lateness_quantile_s(0.99) * 1e3
    requests = f", {stats.requests.summary()}" if args.requests else ""
    _say(args, f"replayed {stats.published} messages{requests}; lateness p99 {p99_ms:.2f} ms (median {p50_ms:.3f} ms)")
    if args.json:
        console.print(json.dumps({"file": args.file, "ns": options.ns, "published": stats.published,
                                  **stats.requests.to_json(), "loops": stats.loops, "lateness_p50_ms": p50_ms,
                                  "lateness_p99_ms": p99_ms, "damage": str(stats.damage) if stats.damage else None,
                                  "left_out": stats.left_out}))
    if stats.damage is not None:
        return _fail("replay", f"{stats.damage}; replayed what came before it", 1, console)
    return 1 if stats.requests.failed else 0


def _replay_started(args: argparse.Namespace, source_ns: str, served: list[str], commanded: list[str]) -> str:
    """``replaying F (a -> b) at rate 1, serving 1 component (b/demo)``, and where requests go."""
    requests = f", re-issuing requests to {', '.join(commanded)} (not served)" if commanded else ""
    return (f"replaying {args.file} ({source_ns or '?'} -> {_ns(args)}) at rate {args.rate:g}, serving "
            f"{_components(served)}{requests}")


def _export(args: argparse.Namespace) -> int:
    from mcap.exceptions import McapError

    from genomz.foxglove.export import ExportError, export_json, why_not_mcap
    from genomz.record.output import why_not_write

    console = args.console
    try:
        refused = why_not_write(args.output, args.force, [args.file]) or why_not_mcap(args.file)
    except OSError as e:
        refused = _os_error_text(e)
    if refused is None and args.log_dir is not None and not Path(args.log_dir).is_dir():
        refused = f"--log-dir {excerpt(args.log_dir)}: not a folder"
    if refused:
        console.error("export", refused)
        return 2
    progress = _ProgressLine(console.err) if console.live and not args.json else None
    try:
        stats = export_json(args.file, args.output, force=args.force, view=args.view, time_mode=args.time,
                            log_dir=args.log_dir, progress=progress, load_deployment=_recorded_deployment)
    except ExportError as e:
        console.error("export", str(e))
        return 2
    except (OSError, McapError) as e:
        console.error("export", _os_error_text(e))
        return 2
    finally:
        if progress is not None:
            progress.clear()
    _say_exported(args, stats)
    if stats.damage is not None:
        console.error("export", f"{stats.damage}; exported what came before it")
        return 1
    return 0


def _recorded_deployment(text: str) -> object:
    """A recording's deployment file (its text) loaded as ``genomz check`` would, for its view;
    a ValueError says why not. Its component specs must be relative paths or modules (looked up
    in the current folder and the installed packages): a recording is not trusted to name files
    to import elsewhere."""
    import tempfile

    from genomz.deploy import DeploymentError, load
    from genomz.deploy.project import use_project

    refused = _unsafe_spec(text)
    if refused:
        raise ValueError(refused)
    with tempfile.TemporaryDirectory(prefix="genomz-export-") as folder:
        path = Path(folder) / "deployment.toml"
        path.write_text(text)
        try:
            d = load(path)
        except DeploymentError as e:
            raise ValueError(str(e)) from None
    use_project(d.project)  # the current folder: its view is imported from there
    return d


def _unsafe_spec(text: str) -> str | None:
    """Why a recorded deployment is not loaded (not TOML; a spec outside the current folder), or None."""
    import tomllib

    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        return f"not TOML: {excerpt(str(e))}"
    components = raw.get("component", {})
    for name, table in (components.items() if isinstance(components, dict) else ()):
        spec = table.get("spec") if isinstance(table, dict) else None
        if isinstance(spec, str) and (Path(spec).is_absolute() or ".." in Path(spec).parts):
            return f"component {excerpt(name)}: spec {excerpt(spec)} is outside the current folder"
    return None


def _say_exported(args: argparse.Namespace, stats) -> None:
    """The figures: one JSON object on stdout with ``--json``, else a line and the notes on stderr."""
    console = args.console
    if args.json:
        console.print(json.dumps({"output": args.output, **stats.as_json()}))
        return
    cut_short = not stats.source_closed and stats.damage is None  # damage is said on its own line
    note = " (source not closed properly: its complete chunks)" if cut_short else ""
    extra = ", ".join(f"{n} {topic}" for topic, n in stats.wellknown.items())
    print(f"exported {stats.messages} messages ({stats.skipped} skipped){' and ' + extra if extra else ''} "
          f"into {args.output}, {stats.time} time{note}", file=console.err, flush=True)
    for text in stats.notes:
        print(f"  note: {text}", file=console.err, flush=True)


class _ProgressLine:
    """``export: 42%`` redrawn on a terminal."""

    def __init__(self, err) -> None:
        self.err = err

    def __call__(self, fraction: float) -> None:
        print(f"\rexport: {100 * fraction:3.0f}%", end="", file=self.err, flush=True)

    def clear(self) -> None:
        print("\r\033[K", end="", file=self.err, flush=True)


def _ns(args: argparse.Namespace) -> str:
    return getattr(args, "ns", None) or default_ns()


def _or_say_why(verb: str, action, console: Console | None = None) -> tuple[object, int]:
    """``(action(), 0)``, or ``(None, exit code)`` after saying on ``console``, in one line, why
    the file could not be read or written: 1 for a damaged file, 2 for one that cannot be opened."""
    from mcap.exceptions import McapError

    from genomz.record.reader import RecordingDamaged

    try:
        return action(), 0
    except RecordingDamaged as e:
        return None, _fail(verb, str(e), 1, console)
    except (OSError, McapError) as e:
        return None, _fail(verb, _os_error_text(e), 2, console)


def _os_error_text(e: Exception) -> str:
    """``out.mcap: no space left on device``: one line, without the errno's number."""
    from genomz.record.stop_notice import disk_error_text

    if isinstance(e, OSError) and e.errno:
        return (f"{e.filename}: " if e.filename else "") + disk_error_text(e)
    return excerpt(str(e), 300)


def _fail(verb: str, text: str, code: int, console: Console | None = None) -> int:
    """Say ``text`` as ``verb``'s error on ``console`` (one JSON object with ``--json``; no
    console: a plain line on stderr) and give ``code`` back."""
    (console or Console()).error(verb, text)
    return code


def _say(args: argparse.Namespace, text: str) -> None:
    """A line for the person at the terminal, on stderr; none with ``--json``."""
    if not args.json:
        print(text, file=args.console.err, flush=True)


def _stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM (instead of KeyboardInterrupt at a random place)."""
    stop = threading.Event()
    forward_signals([signal.SIGINT, signal.SIGTERM], lambda _: stop.set())  # for the process's life
    return stop
