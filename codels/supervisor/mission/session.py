"""A recorded mission (``session.mcap``) as arrays: the twin's ground truth, the supervisor's
telemetry and its mission states."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from genomz.record.reader import RecordingReader, recorded_ns
from genomz.transport import unpack_sample

__all__ = ["Session", "read_session"]

TOPICS = ("twin/port/truth", "supervisor/port/telemetry", "supervisor/port/mission_state")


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
    ns = ns or recorded_ns(path)
    topics = {f"{ns}/{t}": t for t in TOPICS}
    rows: dict[str, list] = {t: [] for t in TOPICS}
    log_s: list[float] = []
    for m in RecordingReader(path).messages():
        topic = topics.get(m.topic)
        if topic is None:
            continue
        rows[topic].append(unpack_sample(m.message.data)[2])
        if topic == "supervisor/port/mission_state":
            log_s.append(m.message.log_time * 1e-9)
    s = Session(states=rows["supervisor/port/mission_state"], state_log_s=log_s)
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
