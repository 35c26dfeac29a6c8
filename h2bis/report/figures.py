"""The figures of a mission run, from its recording (:class:`~h2bis.report.session.Session`):
what ``summary.json`` holds and the issue's goals are checked against (pure numpy).

Measured on the twin's ground truth unless said otherwise:

- per transition: the window the plan gave it when its mode was entered, and when it came;
- per contact (every transition out of an approach mode): the peak force of the contact
  transition, from the first touch to the start of writing (impact and force settling), over
  ``f*``; the impact peak alone (the first :data:`IMPACT_S` after the touch); the pen's speed
  towards the board at the touch; ``n^T C n`` (telemetry) there;
- while writing (modes tracking a stroke): the RMS of ``f - f*``, and the distance of the pen
  tip, on the true board, to the glyph of its stroke once the message's placement is fitted (a
  translation in the board's plane: where the message lands depends on the believed pose, its
  shape on the control);
- the minimum manipulability (telemetry) and the minimum distance of the platform point to the
  true board line, over the mission and over the modes whose potential they are (free moves,
  writing): what the redundancy ablation compares.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from codels.supervisor.mission.automaton import Mission
from codels.supervisor.schemes import Board
from h2bis.report.session import Session

__all__ = ["Interval", "intervals", "summarize", "written_trace", "WritingErrors", "writing_errors", "GOALS",
           "check_goals"]

GOALS = {"peak_force_over_fstar": 1.3, "force_rms_error_over_fstar": 0.1, "path_error_rms_mm": 2.0}
"""The goals of the nominal mission (upper bounds)."""
TOUCH_N = 0.05
"""A true normal force above this is a touch, N."""
IMPACT_S = 0.05
"""The impact: this long after the touch, before the force loop has done much, s."""


@dataclass(frozen=True)
class Interval:
    mode: str
    stroke: int
    start_s: float
    end_s: float


def intervals(state: dict, end_s: float) -> list[Interval]:
    """The modes the mission went through, from the transitions of its last state."""
    out = []
    for r in state["transitions"]:
        out.append(Interval(r["source"], r["stroke"], r["entered_s"], r["t_s"]))
    last = state["transitions"][-1]["target"] if state["transitions"] else state["mode"]
    out.append(Interval(last, state["stroke"], out[-1].end_s if out else state["entered_s"], end_s))
    return out


def _board_of(pose: list[float]) -> Board:
    x, y, z, yaw = pose
    return Board.from_pose(x, y, yaw, z)


def _normal_force(s: Session, board: Board) -> np.ndarray:
    return s.truth_force @ -board.normal


def _between(t: np.ndarray, start: float, end: float) -> np.ndarray:
    return (t >= start) & (t <= end)


def _transitions(state: dict) -> list[dict]:
    return [{"from": r["source"], "to": r["target"], "when": r["when"], "stroke": r["stroke"],
             "planned_s": round(r["planned_s"], 3), "planned_window_s": [round(r["earliest_s"], 3), round(r["latest_s"], 3)],
             "actual_s": round(r["t_s"], 3), "in_window": bool(r["earliest_s"] - 1e-6 <= r["t_s"] <= r["latest_s"] + 0.011),
             **({"reason": r["reason"]} if r["reason"] else {})} for r in state["transitions"]]


def _contacts(s: Session, mission: Mission, state: dict, board: Board, f_star: float) -> list[dict]:
    """Every contact transition (out of an approach mode), and any premature stop that came
    with the pen touching the board (a collision while moving, say)."""
    force = _normal_force(s, board)
    out = []
    records = state["transitions"]
    for i, r in enumerate(records):
        touched = np.max(force[_between(s.truth_t, r["entered_s"], r["t_s"])], initial=0.0) > TOUCH_N
        approach = mission.modes.get(r["source"]) is not None and mission.modes[r["source"]].scheme == "approach"
        stopped = r["target"] == mission.safe_mode
        if not (approach and (touched or not stopped)) and not (stopped and touched):
            continue
        end = records[i + 1]["t_s"] if i + 1 < len(records) else r["t_s"] + 0.5
        if stopped:
            end = s.truth_t[-1] if len(s.truth_t) else r["t_s"]  # until the robot is at rest
        before = _between(s.truth_t, r["entered_s"], r["t_s"]) & (force <= TOUCH_N)
        touch = s.truth_t[before][-1] if before.any() else r["entered_s"]
        peak = float(np.max(force[_between(s.truth_t, touch, end)], initial=0.0))
        impact = float(np.max(force[_between(s.truth_t, touch, touch + IMPACT_S)], initial=0.0))
        i_tel = min(int(np.searchsorted(s.tel_t, touch)), len(s.tel_t) - 1)
        out.append({"t_s": round(float(touch), 3), "from": r["source"], "stroke": r["stroke"], "to": r["target"],
                    "peak_force_n": round(peak, 3), "peak_force_over_fstar": round(peak / f_star, 3),
                    "impact_peak_n": round(impact, 3), "speed_mps": round(_speed_at(s, touch, -board.normal), 5),
                    "impact_potential": round(float(s.tel_impact[i_tel]), 5) if len(s.tel_t) else None})
    return out


def _speed_at(s: Session, t_s: float, direction: np.ndarray, span_s: float = 0.02) -> float:
    i0, i1 = np.searchsorted(s.truth_t, [t_s - span_s, t_s])
    i1 = min(i1, len(s.truth_t) - 1)
    if i1 <= i0:
        return 0.0
    return float((s.truth_pen[i1] - s.truth_pen[i0]) @ direction / (s.truth_t[i1] - s.truth_t[i0]))


def _in_modes(t: np.ndarray, spans: list[Interval]) -> np.ndarray:
    inside = np.zeros(len(t), bool)
    for iv in spans:
        inside |= _between(t, iv.start_s, iv.end_s)
    return inside


def _of_scheme(mission: Mission, spans: list[Interval], scheme: str) -> list[Interval]:
    return [iv for iv in spans if mission.modes.get(iv.mode) is not None and mission.modes[iv.mode].scheme == scheme]


def _writing(mission: Mission, spans: list[Interval]) -> list[Interval]:
    def writes(mode: str) -> bool:
        m = mission.modes.get(mode)
        return m is not None and m.scheme == "track" and m.setpoints.get("target") == "stroke"
    return [iv for iv in spans if writes(iv.mode)]


def written_trace(s: Session, mission: Mission, state: dict, board: Board, end_s: float):
    """The pen tip while writing, in the true board's coordinates, with its stroke index:
    ``(ab (n, 2), stroke (n,), glyphs [(m, 2)], offset (2,))``; ``glyphs`` are the message's
    strokes as placed by the mission (its last believed board), moved by the fitted ``offset``."""
    belief = _board_of(state["board"])
    glyphs = [_coordinates(board, belief.to_world(np.array(g))) for g in state["strokes_ab"]]
    ab, strokes = [np.zeros((0, 2))], [np.zeros(0, int)]
    for iv in _writing(mission, intervals(state, end_s)):
        sel = _between(s.truth_t, iv.start_s, iv.end_s)
        ab.append(_coordinates(board, s.truth_pen[sel]))
        strokes.append(np.full(int(sel.sum()), iv.stroke))
    ab, strokes = np.vstack(ab), np.concatenate(strokes)
    offset = _fit_offset(ab, strokes, glyphs)
    return ab, strokes, [g + offset for g in glyphs], offset


@dataclass(frozen=True)
class WritingErrors:
    """The errors :func:`summarize` quotes, sample by sample while writing (truth): the normal
    force minus ``f*`` (N) and the pen tip's distance to its glyph (m), with their times (s).
    For the path, per sample: the stroke, the pen tip and its nearest glyph point in board
    coordinates (m); ``glyphs`` as fitted (:func:`written_trace`)."""

    force_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    force_error_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    path_stroke: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    path_ab_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    nearest_ab_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    glyphs_ab_m: list[np.ndarray] = field(default_factory=list)
    offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))


def writing_errors(s: Session, mission: Mission, board: Board, f_star: float) -> WritingErrors:
    """The series behind ``force_rms_error_n`` and ``path_error_rms_mm`` / ``_max_mm``: the same
    samples and the same computation as :func:`summarize`'s."""
    state = s.last_state
    if state is None:
        return WritingErrors()
    end_s = state["stamp_s"]
    writing = _writing(mission, intervals(state, end_s))
    in_writing = _in_modes(s.truth_t, writing)
    ab, strokes, glyphs, offset = written_trace(s, mission, state, board, end_s)
    path_t = [s.truth_t[_between(s.truth_t, iv.start_s, iv.end_s)] for iv in writing]
    nearest = _nearest_on_glyphs(ab, strokes, glyphs)
    return WritingErrors(force_t_s=s.truth_t[in_writing], force_error_n=_normal_force(s, board)[in_writing] - f_star,
                         path_t_s=np.concatenate([np.zeros(0), *path_t]),
                         path_error_m=_path_errors_m(ab, nearest) if len(ab) else np.zeros(0),
                         path_stroke=strokes, path_ab_m=ab, nearest_ab_m=nearest, glyphs_ab_m=glyphs, offset_m=offset)


def _coordinates(board: Board, points_m: np.ndarray) -> np.ndarray:
    """Board coordinates (n, 2) of world points (n, 3)."""
    return (np.asarray(points_m) - board.point_m) @ board.rotation[:, 1:]


def _nearest_on_glyphs(ab: np.ndarray, strokes: np.ndarray, glyphs: list[np.ndarray]) -> np.ndarray:
    """For each sample of ``ab`` (n, 2), the nearest point of the glyph of its stroke (n, 2)."""
    nearest = np.zeros((len(ab), 2))
    for k in np.unique(strokes):
        mine = strokes == k
        nearest[mine] = _nearest_on_polyline(ab[mine], glyphs[k])
    return nearest


def _nearest_on_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """The nearest point of the polyline ``line`` (m, 2) to each of ``points`` (n, 2): every
    point against every segment at once (an (n, m - 1) array)."""
    if len(line) == 1:
        return np.repeat(line[:1], len(points), axis=0)
    a, b = line[:-1], line[1:]
    ab = b - a
    sq = np.einsum("ij,ij->i", ab, ab)
    tau = np.clip(np.einsum("nij,ij->ni", points[:, None, :] - a, ab) / np.where(sq > 0, sq, 1.0), 0.0, 1.0)
    near = a + tau[:, :, None] * ab
    closest = np.argmin(np.linalg.norm(near - points[:, None, :], axis=2), axis=1)
    return near[np.arange(len(points)), closest]


def _fit_offset(ab: np.ndarray, strokes: np.ndarray, glyphs: list[np.ndarray], iterations: int = 5) -> np.ndarray:
    """The in-plane translation of the glyphs that best fits the trace (ICP, translation only)."""
    offset = np.zeros(2)
    if not len(ab):
        return offset
    for _ in range(iterations):
        nearest = _nearest_on_glyphs(ab, strokes, [g + offset for g in glyphs])
        offset = offset + np.mean(ab - nearest, axis=0)
    return offset


def _path_errors_m(ab: np.ndarray, nearest: np.ndarray) -> np.ndarray:
    return np.linalg.norm(ab - nearest, axis=1)


def summarize(s: Session, mission: Mission, board: Board, f_star: float, outcome: dict | None = None,
              errors: WritingErrors | None = None) -> dict:
    """The run's figures (see the module's doc); ``board`` is the true board; ``errors``:
    :func:`writing_errors` of the same arguments, when the caller has them already."""
    state = s.last_state
    if state is None:
        return {"outcome": "premature_stop", "reason": _outcome_reason(outcome) or "no mission state recorded"}
    start_s, end_s = s.states[0]["stamp_s"], state["stamp_s"]
    spans = intervals(state, end_s)
    writing = _writing(mission, spans)
    first_move = next((iv for iv in spans if mission.modes.get(iv.mode) is not None
                       and mission.modes[iv.mode].scheme == "move_to"), None)
    after_move = s.tel_t >= (first_move.end_s if first_move else np.inf)
    tracking = _in_modes(s.truth_t, _of_scheme(mission, spans, "track"))
    errors = errors if errors is not None else writing_errors(s, mission, board, f_star)
    path = errors.path_error_m
    contacts = _contacts(s, mission, state, board, f_star)
    mission_span = _between(s.tel_t, start_s, end_s)
    truth_span = _between(s.truth_t, start_s, end_s)
    all_distances = (board.point_m[:2] - s.truth_base[:, :2]) @ -board.normal[:2]
    distance = all_distances[truth_span]
    wall_s = _wall_time_s(s, outcome)
    sim_s = end_s - start_s
    summary = {
        "outcome": state["outcome"] if state["outcome"] != "running" else "premature_stop",
        "reason": state["reason"] or _outcome_reason(outcome),
        "sim_time_s": round(sim_s, 3),
        "wall_time_s": round(wall_s, 3),
        "wall_over_sim": round(wall_s / sim_s, 3) if sim_s > 0 else None,
        "strokes_written": len(writing),
        "strokes": state["strokes"],
        "transitions": _transitions(state),
        "contacts": contacts,
        "peak_force_over_fstar": max((c["peak_force_over_fstar"] for c in contacts), default=0.0),
        "force_rms_error_n": round(_rms(errors.force_error_n), 4),
        "force_rms_error_over_fstar": round(_rms(errors.force_error_n) / f_star, 4),
        "path_error_rms_mm": round(_rms(path) * 1e3, 3),
        "path_error_max_mm": round(float(np.max(path, initial=0.0)) * 1e3, 3),
        "placement_offset_mm": [round(float(x) * 1e3, 2) for x in errors.offset_m],
        "min_manipulability": round(float(np.min(s.tel_manipulability[mission_span], initial=np.inf)), 5)
        if mission_span.any() else None,
        "min_board_distance_m": round(float(np.min(distance, initial=np.inf)), 4) if len(distance) else None,
        "min_manipulability_after_move": _min(s.tel_manipulability[after_move & mission_span], 5),
        "min_board_distance_writing_m": _min(all_distances[tracking], 4),
        "impact_peak_n": round(float(np.mean([c["impact_peak_n"] for c in contacts])), 3) if contacts else None,
        "impact_potential_at_contact": round(float(np.mean([c["impact_potential"] for c in contacts])), 5)
        if contacts and contacts[0]["impact_potential"] is not None else None,
        "believed_board_end": [round(float(x), 4) for x in state["board"]],
        "f_star_n": f_star,
    }
    summary["goals"] = check_goals(summary)
    return summary


def _min(x: np.ndarray, digits: int) -> float | None:
    return round(float(np.min(x)), digits) if len(x) else None


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else 0.0


def _wall_time_s(s: Session, outcome: dict | None) -> float:
    """The mission's wall time: the launcher's, on its monotonic clock, around the mission call
    (``outcome["wall_s"]``); without it, the span of the mission states' log times. Those are
    the realtime clock's, which the system may step while a mission runs: a run here logged a
    28 s mission over 42 s."""
    if outcome and outcome.get("wall_s") is not None:
        return float(outcome["wall_s"])
    return s.state_log_s[-1] - s.state_log_s[0] if len(s.state_log_s) > 1 else 0.0


def _outcome_reason(outcome: dict | None) -> str:
    if not outcome or outcome.get("status") == "done":
        return ""
    detail = outcome.get("detail")
    return detail.get("reason", str(detail)) if isinstance(detail, dict) else str(detail or outcome.get("exception", ""))


def check_goals(summary: dict) -> dict:
    """Each of :data:`GOALS`: the figure, the bound, and whether it is met."""
    return {k: {"value": summary.get(k), "max": bound, "met": summary.get(k) is not None and summary[k] <= bound}
            for k, bound in GOALS.items()}
