"""Where a process records what it publishes: the runtime writes to a sink, never to a file.

The runtime knows nothing of the recording format: its out ports, traces and clock master hand
each published sample to the sink they were given, and the process entry point
(:mod:`genomz.process`) decides what that sink is (a tap file of the run folder,
:class:`genomz.record.tap.Tap`, when the launcher records). Hosting a component without one
loads no recording code at all.
"""

from __future__ import annotations

from typing import Mapping, Protocol

__all__ = ["Sink"]


class Sink(Protocol):
    """What the runtime needs of a recording: samples and interfaces in, closed at the end."""

    def sample(self, key: str, data: bytes) -> None:
        """Record ``data`` published on ``key`` now; must not block the publisher."""
        ...

    def interface(self, key: str, interface: Mapping) -> None:
        """Record a hosted component's interface (the schemas of the samples to come)."""
        ...

    def close(self) -> None:
        """Write what is pending and release the sink."""
        ...
