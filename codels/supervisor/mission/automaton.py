"""The mission as data: a hybrid automaton read from a TOML file (paper Fig. 4 and Table I).

A mission file (``deploy/missions/blackboard.toml``) declares, and :func:`load` validates:

- ``name``, ``doc``, ``initial`` (the mode the mission starts in);
- ``[parameters]``: the mission's constants, numbers with their unit in their name; the
  activity's inputs may override some (``force_n``, ``writing_speed_mps``...);
- ``[thresholds]``: named values derived from the parameters: a number, a parameter's name, or
  ``{ scale = k, of = "parameter", plus = c }`` (``k * parameter + c``);
- ``[mode.NAME]``: a control scheme of the supervisor (``hold``, ``move_to``, ``approach``,
  ``track``, ``lift``) with its set-points (names of quantities), its use of the redundancy
  (``manipulability``, ``impact``, ``board_distance`` or ``none``; a free move's ``platform``:
  ``free`` or ``still``), or ``final = "normal_stop"`` | ``"premature_stop"`` for the end modes;
- ``[event.NAME]``: a signal (:data:`SIGNALS`) ``above`` or ``below`` a quantity;
- ``[[transition]]``: ``from`` a mode ``to`` another ``when`` all its events hold; the first
  listed transition of a mode that fires wins. ``windowed``: the planner gives it a time window
  and firing before it is an anomaly; ``update_board``: the believed board is re-estimated from
  the contacts when it fires; ``reason``: why, for transitions into a premature stop;
- ``[[monitor]]``: anomaly rules, in some modes (``"*"``: all non-final ones): a signal above a
  quantity stops the mission prematurely with the rule's reason.

A quantity is a number or the name of a parameter, a threshold, or what the planner computes
(:data:`PLANNED`: per mode instance, such as its duration and time window). Nothing here knows
H2bis: the planner (:mod:`codels.supervisor.mission.planner`) gives quantities their values, the execution
(:mod:`codels.supervisor.mission.execution`) measures the signals.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from genomz.suggest import closest

__all__ = ["Mission", "Mode", "Event", "Transition", "MonitorRule", "MissionError", "load", "loads",
           "SCHEMES", "SIGNALS", "PLAN_SIGNALS", "PLANNED", "OUTCOMES", "events_true", "first_enabled",
           "planned_exit", "resolve"]

SCHEMES: dict[str, str | None] = {"hold": None, "move_to": "manipulability", "approach": "impact",
                                  "track": "board_distance", "lift": None}
"""Each control scheme and the potential it may climb through the redundancy (Table I)."""

SETPOINTS: dict[str, tuple[str, ...]] = {
    "hold": ("duration",), "move_to": ("target", "standoff", "speed"), "approach": ("speed",),
    "track": ("target", "force"), "lift": ("distance", "speed"),
}
"""The set-points each scheme needs (``track`` also needs ``speed`` for a stroke and
``duration`` for a dwell)."""

TARGETS = {"move_to": ("stroke_start",), "track": ("stroke", "here")}
"""``stroke_start``: the pen facing the board at the current stroke's first point, ``standoff``
in front of it; ``stroke``: the current stroke; ``here``: the pen's own point (a dwell)."""

SIGNALS: dict[str, str] = {
    "time_in_mode_s": "time since the mode was entered, s",
    "sensed_s": "time since every sensor port has been fresh without a break, s",
    "normal_force_n": "measured force along the believed board's inward normal, N (offset removed)",
    "force_n": "norm of the measured force, N",
    "normal_speed_mps": "pen speed towards the board (along the inward normal), m/s, over 50 ms",
    "speed_error_mps": "norm of the pen velocity minus the plan's, m/s, over 50 ms",
    "position_error_m": "distance of the pen to its reference, m",
    "force_error_n": "|f* - normal force| in a force-controlled mode, N (0 elsewhere)",
    "strokes_left": "strokes still to write after the one in hand",
}
PLAN_SIGNALS = frozenset({"strokes_left"})
"""Signals the plan knows in advance: the planner follows the transitions they select."""

PLANNED: dict[str, str] = {
    "duration_s": "the mode's nominal duration, s",
    "window_start_s": "earliest time in the mode of its planned exit, s",
    "window_end_s": "latest time in the mode of its planned exit, s",
    "standoff_m": "distance in front of the board the pen should reach: the board's uncertainty "
                  "at the target point plus the clearance, m",
    "next_standoff_m": "the standoff of the next stroke's start, m",
}
"""Quantities the planner computes for each mode instance (codels/supervisor/mission/planner.py)."""

OUTCOMES = ("normal_stop", "premature_stop")
MODE_KEYS = ("doc", "task", "scheme", "redundancy", "final", "target", "standoff", "speed", "force",
             "duration", "distance", "force_integral", "platform", "wait_for_sensors", "measure_force_offset",
             "advance_stroke")
PLATFORM = ("free", "still")
"""How a free move (move_to, lift) uses the platform: as cheaply as the arm, or weighted to stay
still (as while writing)."""
OPTIONAL_SETPOINTS = {"track": ("force_integral",)}
"""Set-points a scheme may take: ``force_integral`` (1/s), integral action on the force."""
TOP_KEYS = ("name", "doc", "initial", "parameters", "thresholds", "mode", "event", "transition", "monitor")


class MissionError(ValueError):
    """A mission file is refused: ``file: key: message``."""

    def __init__(self, file: str, key: str, message: str):
        self.file, self.key, self.message = file, key, message
        super().__init__(f"{file}: {key}: {message}" if key else f"{file}: {message}")


Quantity = float | str


@dataclass(frozen=True)
class Mode:
    name: str
    scheme: str | None
    redundancy: str = "none"
    final: str | None = None
    setpoints: Mapping[str, Any] = field(default_factory=dict)
    doc: str = ""
    task: str = ""
    wait_for_sensors: bool = False
    measure_force_offset: bool = False
    advance_stroke: bool = False
    platform: str = "free"

    @property
    def potential(self) -> str | None:
        """The potential this mode climbs through the redundancy, or None."""
        return None if self.redundancy == "none" else self.redundancy


@dataclass(frozen=True)
class Event:
    name: str
    signal: str
    threshold: Quantity
    above: bool
    doc: str = ""

    def holds(self, signals: Mapping[str, float], quantities: Mapping[str, float]) -> bool:
        value, limit = signals.get(self.signal), resolve(self.threshold, quantities)
        if value is None or limit is None:
            return False
        return value > limit if self.above else value < limit


@dataclass(frozen=True)
class Transition:
    source: str
    when: tuple[str, ...]
    target: str
    reason: str = ""
    windowed: bool = False
    update_board: bool = False

    @property
    def label(self) -> str:
        return f"{self.source} -> {self.target} [{' & '.join(self.when)}]"


@dataclass(frozen=True)
class MonitorRule:
    name: str
    modes: tuple[str, ...]
    signal: str
    threshold: Quantity
    reason: str


@dataclass(frozen=True)
class Mission:
    name: str
    doc: str
    initial: str
    parameters: Mapping[str, float]
    thresholds: Mapping[str, Any]
    modes: Mapping[str, Mode]
    events: Mapping[str, Event]
    transitions: tuple[Transition, ...]
    monitor: tuple[MonitorRule, ...]
    file: str = "<mission>"

    def transitions_from(self, mode: str) -> tuple[Transition, ...]:
        return tuple(t for t in self.transitions if t.source == mode)

    def rules_in(self, mode: str) -> tuple[MonitorRule, ...]:
        return tuple(r for r in self.monitor if mode in r.modes)

    @property
    def safe_mode(self) -> str:
        """The premature-stop mode: where anomalies lead."""
        return next(m.name for m in self.modes.values() if m.final == "premature_stop")

    def with_parameters(self, overrides: Mapping[str, float]) -> "Mission":
        """The same mission with some parameters replaced (only declared ones)."""
        unknown = sorted(set(overrides) - set(self.parameters))
        if unknown:
            raise MissionError(self.file, f"parameters.{unknown[0]}", "not a parameter of this mission")
        return dataclasses.replace(self, parameters={**self.parameters, **{k: float(v) for k, v in overrides.items()}})

    def quantities(self) -> dict[str, float]:
        """The parameters and the thresholds' values (the planner adds the planned ones)."""
        values = dict(self.parameters)
        for name, t in self.thresholds.items():
            values[name] = t if isinstance(t, float) else t["scale"] * self.parameters[t["of"]] + t["plus"]
        return values


# -- interpretation ---------------------------------------------------------------------------------
def resolve(q: Quantity, quantities: Mapping[str, float]) -> float | None:
    """A quantity's value: a number as is, a name looked up (None when not known now)."""
    if isinstance(q, str):
        value = quantities.get(q)
        return None if value is None else float(value)
    return float(q)


def events_true(mission: Mission, names: set[str] | tuple[str, ...], signals: Mapping[str, float],
                quantities: Mapping[str, float]) -> set[str]:
    """The events among ``names`` that hold now."""
    return {n for n in names if mission.events[n].holds(signals, quantities)}


def first_enabled(mission: Mission, mode: str, signals: Mapping[str, float],
                  quantities: Mapping[str, float]) -> Transition | None:
    """The first transition out of ``mode`` whose events all hold, or None."""
    transitions = mission.transitions_from(mode)
    holding = events_true(mission, {e for t in transitions for e in t.when}, signals, quantities)
    return next((t for t in transitions if set(t.when) <= holding), None)


def planned_exit(mission: Mission, mode: str, plan_signals: Mapping[str, float],
                 quantities: Mapping[str, float]) -> Transition:
    """The transition the plan expects out of ``mode``: the first one that does not lead to the
    premature stop and whose plan-signal events (:data:`PLAN_SIGNALS`) hold; the other events
    (times, sensor thresholds) are taken to happen as planned."""
    for t in mission.transitions_from(mode):
        if mission.modes[t.target].final == "premature_stop":
            continue
        planned = [mission.events[e] for e in t.when if mission.events[e].signal in PLAN_SIGNALS]
        if all(e.holds(plan_signals, quantities) for e in planned):
            return t
    raise MissionError(mission.file, f"mode.{mode}", "no planned way out of this mode")


# -- loading ----------------------------------------------------------------------------------------
def load(path: str | Path) -> Mission:
    """Read and validate a mission file."""
    file = Path(path)
    try:
        text = file.read_text()
    except OSError as e:
        raise MissionError(str(file), "", f"cannot read: {e.strerror}") from e
    return loads(text, str(file))


def loads(text: str, file: str = "<mission>") -> Mission:
    """Validate a mission given as TOML text."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MissionError(file, "", f"not TOML: {e}") from e
    return _Validator(file).mission(raw)


def _hint(name: str, allowed: tuple[str, ...] | list[str]) -> str:
    """' (did you mean 'x'?)', or the list of what is allowed when nothing is close."""
    close = closest(name, list(allowed))
    return f" (did you mean {close!r}?)" if close else f" (known: {', '.join(allowed)})"


class _Validator:
    def __init__(self, file: str):
        self.file = file

    def fail(self, key: str, message: str) -> MissionError:
        return MissionError(self.file, key, message)

    def known(self, table: Mapping[str, Any], where: str, allowed: tuple[str, ...]) -> None:
        for key in table:
            if key not in allowed:
                raise self.fail(f"{where}{key}", f"unknown key{_hint(key, allowed)}")

    def one_of(self, value: Any, key: str, allowed: tuple[str, ...] | list[str], what: str) -> str:
        if value not in allowed:
            raise self.fail(key, f"unknown {what} {value!r}{_hint(str(value), allowed)}")
        return value

    def table(self, raw: Mapping[str, Any], key: str, required: bool = False) -> dict:
        value = raw.get(key, None)
        if value is None:
            if required:
                raise self.fail(key, "missing")
            return {}
        if not isinstance(value, dict):
            raise self.fail(key, "expected a table")
        return value

    def text(self, raw: Mapping[str, Any], key: str, where: str, default: str | None = None) -> str:
        value = raw.get(key, default)
        if value is None:
            raise self.fail(f"{where}{key}", "missing")
        if not isinstance(value, str):
            raise self.fail(f"{where}{key}", f"expected a string, got {value!r}")
        return value

    def flag(self, raw: Mapping[str, Any], key: str, where: str) -> bool:
        value = raw.get(key, False)
        if not isinstance(value, bool):
            raise self.fail(f"{where}{key}", f"expected true or false, got {value!r}")
        return value

    # -- the parts ----------------------------------------------------------------------------
    def mission(self, raw: dict) -> Mission:
        self.known(raw, "", TOP_KEYS)
        name = self.text(raw, "name", "")
        parameters = self.parameters(self.table(raw, "parameters"))
        thresholds = self.thresholds(self.table(raw, "thresholds"), parameters)
        self.names = set(parameters) | set(thresholds) | set(PLANNED)
        modes = {n: self.mode(n, t) for n, t in self.table(raw, "mode", required=True).items()}
        if not modes:
            raise self.fail("mode", "no mode declared")
        initial = self.one_of(self.text(raw, "initial", ""), "initial", list(modes), "mode")
        events = {n: self.event(n, t) for n, t in self.table(raw, "event").items()}
        transitions = tuple(self.transition(i, t, modes, events) for i, t in enumerate(self.list(raw, "transition")))
        monitor = tuple(self.rule(i, t, modes) for i, t in enumerate(self.list(raw, "monitor")))
        mission = Mission(name, self.text(raw, "doc", "", ""), initial, parameters, thresholds, modes, events,
                          transitions, monitor, self.file)
        self.structure(mission)
        return mission

    def list(self, raw: Mapping[str, Any], key: str) -> list[dict]:
        value = raw.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise self.fail(key, f"expected [[{key}]] tables")
        return value

    def parameters(self, table: dict) -> dict[str, float]:
        out = {}
        for key, value in table.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise self.fail(f"parameters.{key}", f"expected a number, got {value!r}")
            out[key] = float(value)
        return out

    def thresholds(self, table: dict, parameters: Mapping[str, float]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in table.items():
            where = f"thresholds.{key}"
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                out[key] = float(value)
            elif isinstance(value, str):
                out[key] = {"scale": 1.0, "of": self.one_of(value, where, list(parameters), "parameter"), "plus": 0.0}
            elif isinstance(value, dict):
                self.known(value, where + ".", ("scale", "of", "plus"))
                of = self.one_of(value.get("of"), where + ".of", list(parameters), "parameter")
                numbers = {k: value.get(k, d) for k, d in (("scale", 1.0), ("plus", 0.0))}
                for k, v in numbers.items():
                    if isinstance(v, bool) or not isinstance(v, (int, float)):
                        raise self.fail(f"{where}.{k}", f"expected a number, got {v!r}")
                out[key] = {"scale": float(numbers["scale"]), "of": of, "plus": float(numbers["plus"])}
            else:
                raise self.fail(where, "expected a number, a parameter name or { scale, of, plus }")
        return out

    def quantity(self, value: Any, key: str) -> Quantity:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str):
            return self.one_of(value, key, sorted(self.names), "quantity")
        raise self.fail(key, f"expected a number or a quantity's name, got {value!r}")

    def mode(self, name: str, t: Any) -> Mode:
        where = f"mode.{name}."
        if not isinstance(t, dict):
            raise self.fail(f"mode.{name}", "expected a table")
        self.known(t, where, MODE_KEYS)
        flags = {k: self.flag(t, k, where) for k in ("wait_for_sensors", "measure_force_offset", "advance_stroke")}
        common = {"doc": self.text(t, "doc", where, ""), "task": self.text(t, "task", where, "")}
        if "final" in t:
            final = self.one_of(t["final"], where + "final", OUTCOMES, "outcome")
            extra = sorted(set(t) - {"final", "doc", "task"})
            if extra:
                raise self.fail(where + extra[0], "a final mode has no scheme nor set-points")
            return Mode(name, None, final=final, **common)
        scheme = self.one_of(self.text(t, "scheme", where), where + "scheme", list(SCHEMES), "scheme")
        redundancy = self.text(t, "redundancy", where, "none")
        allowed = ("none",) + ((SCHEMES[scheme],) if SCHEMES[scheme] else ())
        if redundancy not in allowed:
            raise self.fail(where + "redundancy", f"scheme {scheme} climbs "
                            + (f"the {SCHEMES[scheme]} potential or none" if SCHEMES[scheme] else "no potential")
                            + f", not {redundancy!r}")
        setpoints = self.setpoints(t, where, scheme)
        platform = self.one_of(t.get("platform", "free"), where + "platform", PLATFORM, "platform use")
        if platform != "free" and scheme not in ("move_to", "lift"):
            raise self.fail(where + "platform", f"only move_to and lift modes choose how they use the platform")
        return Mode(name, scheme, redundancy, None, setpoints, **common, **flags, platform=platform)

    def setpoints(self, t: dict, where: str, scheme: str) -> dict[str, Any]:
        needed = list(SETPOINTS[scheme])
        if scheme == "track":
            needed.append("speed" if t.get("target") == "stroke" else "duration")
        out: dict[str, Any] = {}
        for key in needed:
            if key not in t:
                raise self.fail(where + key, f"missing: scheme {scheme} needs {', '.join(needed)}")
            if key == "target":
                out[key] = self.one_of(t[key], where + key, TARGETS[scheme], "target")
            else:
                out[key] = self.quantity(t[key], where + key)
        optional = [k for k in OPTIONAL_SETPOINTS.get(scheme, ()) if k in t]
        for key in optional:
            out[key] = self.quantity(t[key], where + key)
        extra = sorted(set(t) & {"target", "standoff", "speed", "force", "duration", "distance", "force_integral"}
                       - set(needed) - set(optional))
        if extra:
            raise self.fail(where + extra[0], f"not a set-point of scheme {scheme} (it takes {', '.join(needed)})")
        return out

    def event(self, name: str, t: Any) -> Event:
        where = f"event.{name}."
        if not isinstance(t, dict):
            raise self.fail(f"event.{name}", "expected a table")
        self.known(t, where, ("doc", "signal", "above", "below"))
        signal = self.one_of(self.text(t, "signal", where), where + "signal", list(SIGNALS), "signal")
        if ("above" in t) == ("below" in t):
            raise self.fail(f"event.{name}", "give one threshold: above = ... or below = ...")
        key = "above" if "above" in t else "below"
        return Event(name, signal, self.quantity(t[key], where + key), key == "above", self.text(t, "doc", where, ""))

    def transition(self, i: int, t: dict, modes: Mapping[str, Mode], events: Mapping[str, Event]) -> Transition:
        where = f"transition.{i}."
        self.known(t, where, ("from", "when", "to", "reason", "windowed", "update_board"))
        source = self.one_of(self.text(t, "from", where), where + "from", list(modes), "mode")
        target = self.one_of(self.text(t, "to", where), where + "to", list(modes), "mode")
        if modes[source].final:
            raise self.fail(where + "from", f"{source} is a final mode: nothing leaves it")
        when = t.get("when")
        if isinstance(when, str):
            when = [when]
        if not when or not isinstance(when, list):
            raise self.fail(where + "when", "expected a list of one or more events")
        for e in when:
            self.one_of(e, where + "when", list(events), "event")
        reason = self.text(t, "reason", where, "")
        if modes[target].final == "premature_stop" and not reason:
            raise self.fail(where + "reason", f"missing: a transition into {target} says why")
        return Transition(source, tuple(when), target, reason, self.flag(t, "windowed", where),
                          self.flag(t, "update_board", where))

    def rule(self, i: int, t: dict, modes: Mapping[str, Mode]) -> MonitorRule:
        where = f"monitor.{i}."
        self.known(t, where, ("name", "modes", "signal", "above", "reason"))
        name = self.text(t, "name", where)
        listed = t.get("modes", "*")
        running = [m for m in modes if not modes[m].final]
        if listed == "*":
            listed = running
        if not isinstance(listed, list) or not listed:
            raise self.fail(where + "modes", "expected a list of modes or \"*\"")
        for m in listed:
            self.one_of(m, where + "modes", running, "non-final mode")
        signal = self.one_of(self.text(t, "signal", where), where + "signal", list(SIGNALS), "signal")
        if "above" not in t:
            raise self.fail(where + "above", "missing: a rule fires above a threshold")
        return MonitorRule(name, tuple(listed), signal, self.quantity(t["above"], where + "above"),
                           self.text(t, "reason", where))

    def structure(self, m: Mission) -> None:
        """Every mode reachable from the initial one; from every one a normal stop reachable;
        one premature-stop mode for the anomalies; every running mode has a way out."""
        finals = {o: [n for n, mode in m.modes.items() if mode.final == o] for o in OUTCOMES}
        if not finals["normal_stop"]:
            raise self.fail("mode", 'no mode with final = "normal_stop"')
        if len(finals["premature_stop"]) != 1:
            raise self.fail("mode", 'expected exactly one mode with final = "premature_stop" (the safe state)')
        for name, mode in m.modes.items():
            if not mode.final and not m.transitions_from(name):
                raise self.fail(f"mode.{name}", "no transition leaves this mode")
        reached, frontier = {m.initial}, [m.initial]
        while frontier:
            for t in m.transitions_from(frontier.pop()):
                if t.target not in reached:
                    reached.add(t.target)
                    frontier.append(t.target)
        unreached = [n for n in m.modes if n not in reached and n != m.safe_mode]
        if unreached:
            raise self.fail(f"mode.{unreached[0]}", f"not reachable from {m.initial}")
        can_end = set(finals["normal_stop"])
        changed = True
        while changed:
            changed = False
            for t in m.transitions:
                if t.target in can_end and t.source not in can_end:
                    can_end.add(t.source)
                    changed = True
        stuck = [n for n in m.modes if not m.modes[n].final and n not in can_end]
        if stuck:
            raise self.fail(f"mode.{stuck[0]}", "no normal stop can be reached from this mode")
