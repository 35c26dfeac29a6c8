"""The launcher's progress lines while a mission runs (``[mission] progress``).

A line each time one of the chosen fields of a port changes, for instance, with
``progress = { port = "supervisor/mission_state", fields = ["mode", "stroke"] }``::

      17.62 s simulated, 11.3 s wall: mode PRESS, stroke 0

The time is the port sample's own stamp (the simulated time under lockstep) and the wall time
since the printer started; in real time the stamp is wall time too and only the latter shows.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable

from genomz.client import Client, PortReader
from genomz.deploy.specs import ProgressSpec

__all__ = ["ProgressPrinter"]

POLL_S = 0.1
"""How often the printing thread looks whether it should stop, when no sample comes."""
LINGER_S = 0.3
"""How long it goes on after the mission's reply: a sample written just before the reply may
still be on its way (the last mode, typically)."""


class ProgressPrinter:
    """Use as a context manager around the wait for the mission's reply."""

    def __init__(self, client: Client, spec: ProgressSpec, say: Callable[[str], None], simulated: bool):
        comp, _, port = spec.port.partition("/")
        self._reader = PortReader(client, comp, port)
        self._fields = spec.fields
        self._say = say
        self._simulated = simulated
        self._stop_at = math.inf
        self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
        self._started = math.nan
        """When the printer was entered (monotonic, s)."""

    def __enter__(self) -> "ProgressPrinter":
        self._started = time.monotonic()
        self._reader.subscribe()
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stop_at = time.monotonic() + LINGER_S
        self._thread.join(LINGER_S + POLL_S + 1)
        self._reader.close()

    def _run(self) -> None:
        shown: tuple | None = None
        while time.monotonic() < self._stop_at:
            for sample in self._reader.samples(timeout=POLL_S):
                values = self._values(sample.value)
                if values != shown:
                    shown = values
                    self._say(self.line(sample.timestamp, time.monotonic() - self._started, values))
                if time.monotonic() >= self._stop_at:
                    return

    def _values(self, value: Any) -> tuple:
        return tuple(value.get(f) for f in self._fields) if isinstance(value, dict) else ()

    def line(self, stamp_s: float, wall_s: float, values: tuple) -> str:
        """One progress line: when, then ``field value`` for each field."""
        shown = ", ".join(f"{f} {_short(v)}" for f, v in zip(self._fields, values))
        when = f"{stamp_s:8.2f} s simulated, {wall_s:5.1f} s wall" if self._simulated else f"{wall_s:8.2f} s"
        return f"  {when}: {shown}"


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."
