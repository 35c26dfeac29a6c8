"""A recorded mission as arrays: the twin's ground truth, the supervisor's telemetry and its
mission states; from its ``session.mcap``, or from the taps the launcher has not merged yet."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Iterable, Protocol

import numpy as np

from genomz.record.reader import RecordingReader, recorded_ns
from genomz.transport import unpack_sample

__all__ = ["Session", "read_session", "session_of", "Recorded"]

TOPICS = ("twin/port/truth", "supervisor/port/telemetry", "supervisor/port/mission_state")


class Recorded(Protocol):
    """A recording's samples by key, without its file (:class:`genomz.record.merge.TapSamples`)."""

    def of(self, keys: Iterable[str]) -> dict[str, list[tuple[int, bytes]]]: ...


@dataclass
class Session:
    """``truth_*``: every twin tick (5 ms); ``tel_*``: every control period (10 ms);
    ``states``: the mission states, with ``state_log_s`` their wall-clock arrival times (s)."""

    truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth_base: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    truth_pen: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    truth_force: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    tel_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tel_xi: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    tel_xi_des: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    tel_f: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    tel_f_des: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    tel_manipulability: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tel_impact: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tel_board_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tel_scheme: list[str] = field(default_factory=list)
    states: list[dict] = field(default_factory=list)
    state_log_s: list[float] = field(default_factory=list)

    @property
    def last_state(self) -> dict | None:
        return self.states[-1] if self.states else None

    @property
    def first_state(self) -> dict | None:
        return self.states[0] if self.states else None


def read_session(path: str | os.PathLike[str], ns: str | None = None) -> Session:
    """The truth, telemetry and mission states of a recording (namespace: the recorded one)."""
    keys = _keys(ns or recorded_ns(path))
    rows: dict[str, list[tuple[int, bytes]]] = {k: [] for k in keys}
    for m in RecordingReader(path).messages():
        samples = rows.get(m.topic)
        if samples is not None:
            samples.append((m.message.log_time, m.message.data))
    return _session({keys[k]: samples for k, samples in rows.items()})


def session_of(recorded: Recorded, ns: str) -> Session:
    """:func:`read_session` of the recording ``recorded`` stands for (the launcher's taps,
    before or while they merge: :class:`genomz.record.merge.TapSamples`), namespace ``ns``."""
    keys = _keys(ns)
    return _session({keys[k]: samples for k, samples in recorded.of(list(keys)).items()})


def _keys(ns: str) -> dict[str, str]:
    return {f"{ns}/{t}": t for t in TOPICS}


def _session(recorded: dict[str, list[tuple[int, bytes]]]) -> Session:
    """The session from each topic's samples ``(log_ns, data)``, in the recording's order."""
    rows = {t: [unpack_sample(data)[2] for _, data in recorded[t]] for t in TOPICS}
    s = Session(states=rows["supervisor/port/mission_state"],
                state_log_s=[log_ns * 1e-9 for log_ns, _ in recorded["supervisor/port/mission_state"]])
    truth = rows["twin/port/truth"]
    if truth:
        s.truth_t = np.array([v["stamp_s"] for v in truth])
        s.truth_base = np.array([v["base"] for v in truth])
        s.truth_pen = np.array([v["pen_position"] for v in truth])
        s.truth_force = np.array([v["contact_force_n"] for v in truth])
    tel = rows["supervisor/port/telemetry"]
    if tel:
        s.tel_t = np.array([v["stamp_s"] for v in tel])
        for name in ("xi", "xi_des", "f", "f_des"):
            setattr(s, f"tel_{name}", np.array([v[name] for v in tel]))
        s.tel_manipulability = np.array([v["manipulability"] for v in tel])
        s.tel_impact = np.array([v["impact"] for v in tel])
        s.tel_board_distance = np.array([v["board_distance"] for v in tel])
        s.tel_scheme = [v["scheme"] for v in tel]
    return s
