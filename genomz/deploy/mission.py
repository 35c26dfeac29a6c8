"""A deployment's mission (``[mission]``): the one call the launcher makes once all is up,
its progress lines while it runs, and its outcome as ``launch.json`` keeps it."""

from __future__ import annotations

import contextlib
import time
from typing import Callable

import genomz
from genomz.client import Client, NoAnswer, RemoteError
from genomz.deploy.progress import ProgressPrinter
from genomz.deploy.specs import Deployment, ProgressSpec

__all__ = ["run_mission", "ClockStuck", "EXIT_OK", "EXIT_MISSION_FAILED"]

EXIT_OK = 0
EXIT_MISSION_FAILED = 1


class ClockStuck(RuntimeError):
    """The lockstep clock gave up on a tick (the reason names the tick and whom it waited for)."""


def _since(started_s: float) -> float:
    """Seconds since ``started_s`` (``time.monotonic``), to the millisecond."""
    return round(time.monotonic() - started_s, 3)


def run_mission(d: Deployment, client: Client, say: Callable[[str], None], start_clock: Callable[[], None],
                on_progress: Callable[[dict], None]) -> tuple[int, dict]:
    """Call the mission, start the clock once it is queued (in lockstep, before tick 0: the
    same run every time), wait for its reply (``on_progress`` at each of its reports may raise
    to stop the wait): the exit code and the outcome."""
    m = d.mission
    assert m is not None
    comp, _, service = m.call.partition(".")
    proxy = client.component(comp, timeout=5)
    say(f"mission: {m.call}({', '.join(f'{k}={v!r}' for k, v in m.args.items())})")
    started = time.monotonic()
    try:
        reply = proxy.call(service, wait=False, **m.args)
        with _progress_printer(d, client, m.progress, say):
            start_clock()
            outcome = (reply.wait(timeout=m.timeout_s, on_progress=on_progress)
                       if isinstance(reply, genomz.Request) else reply)
    except RemoteError as e:
        wall_s = _since(started)
        say(f"mission failed after {wall_s:.1f} s: {e}")
        return EXIT_MISSION_FAILED, {"status": "error", "exception": e.name, "detail": e.detail, "wall_s": wall_s}
    except (NoAnswer, TimeoutError) as e:
        outcome = {"status": "error", "exception": type(e).__name__, "detail": str(e), "wall_s": _since(started)}
        say(f"mission failed: {e}")
        return EXIT_MISSION_FAILED, outcome
    wall_s = _since(started)
    say(f"mission done in {wall_s:.1f} s: {outcome}")
    return EXIT_OK, {"status": "done", "output": outcome, "wall_s": wall_s}


def _progress_printer(d: Deployment, client: Client, progress: ProgressSpec | None,
                      say: Callable[[str], None]) -> contextlib.AbstractContextManager:
    """Progress lines while the mission runs (``[mission] progress``), or nothing."""
    if progress is None:
        return contextlib.nullcontext()
    return ProgressPrinter(client, progress, say, simulated=d.clock == "lockstep")
