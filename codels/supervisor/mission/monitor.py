"""Anomalies: what the uncertainties of the plan cannot explain, each a premature stop with its
reason (pure functions).

- a monitor rule of the mission file: a controlled variable far from its plan
  (:func:`rule_fired`);
- a windowed transition firing before its window (:func:`early_transition`); one that does not
  come by its window's end is an event of the file (``no_contact``, ``still_in_contact``);
- a transition into the premature stop declared by the file, with its reason and the figures
  that made it fire (:func:`transition_reason`);
- a control scheme that cannot go on (:func:`scheme_fault_reason`);
- a component lost: one of the supervisor's in ports never written, gone stale, or its writer's
  liveliness token gone, named by the component that writes it (:func:`component_lost_reason`).
"""

from __future__ import annotations

from typing import Mapping

from codels.supervisor.mission.automaton import Mission, MonitorRule, Transition, resolve

__all__ = ["rule_fired", "early_transition", "transition_reason", "scheme_fault_reason",
           "component_lost_reason", "PORT_SOURCES"]

PORT_SOURCES = {"odometry": "locomotion", "joint_state": "arm", "wrench": "force"}
"""The component behind each of the supervisor's in ports (docs/h2bis-ports.md)."""

_UNITS = (("_mps", 1e2, "cm/s", ".2f"), ("_n", 1.0, "N", ".2f"), ("_m", 1e3, "mm", ".1f"), ("_s", 1.0, "s", ".2f"))


def _shown(signal: str, value: float) -> str:
    for suffix, scale, unit, spec in _UNITS:
        if signal.endswith(suffix):
            return f"{value * scale:{spec}} {unit}"
    return f"{value:.3g}"


def rule_fired(mission: Mission, mode: str, signals: Mapping[str, float],
               quantities: Mapping[str, float]) -> str | None:
    """The reason of the first monitor rule of ``mode`` whose signal is above its threshold."""
    for rule in mission.rules_in(mode):
        value, limit = signals.get(rule.signal), resolve(rule.threshold, quantities)
        if value is not None and limit is not None and value > limit:
            return _rule_reason(rule, value, limit)
    return None


def _rule_reason(rule: MonitorRule, value: float, limit: float) -> str:
    return f"{rule.reason} ({rule.signal} {_shown(rule.signal, value)} > {_shown(rule.signal, limit)})"


def early_transition(t: Transition, time_in_mode_s: float, quantities: Mapping[str, float]) -> str | None:
    """Why a windowed transition firing now is an anomaly: before its window's start."""
    start = quantities.get("window_start_s")
    if not t.windowed or start is None or time_in_mode_s >= start:
        return None
    return (f"{t.label} before its window: {time_in_mode_s:.2f} s in {t.source}, "
            f"window {start:.2f}-{quantities.get('window_end_s', float('nan')):.2f} s")


def transition_reason(mission: Mission, t: Transition, signals: Mapping[str, float],
                      quantities: Mapping[str, float]) -> str:
    """The file's reason for a transition into the premature stop, with its events' figures."""
    figures = []
    for name in t.when:
        e = mission.events[name]
        value, limit = signals.get(e.signal), resolve(e.threshold, quantities)
        if value is not None and limit is not None:
            figures.append(f"{e.signal} {_shown(e.signal, value)} {'>' if e.above else '<'} "
                           f"{_shown(e.signal, limit)}")
    return f"{t.reason} ({', '.join(figures)})" if figures else t.reason


def scheme_fault_reason(name: str, detail: Mapping[str, object]) -> str:
    """A control scheme's exception as a reason: ``contact_lost (force_n=0.3)``."""
    shown = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in detail.items())
    return f"{name} ({shown})" if shown else name


def component_lost_reason(port: str, age_s: float | None, gone: bool = False) -> str:
    """A sensing fault as a lost component: ``component lost: arm (joint_state stale for 0.11 s)``;
    ``gone``: its writer's liveliness token went away."""
    component = PORT_SOURCES.get(port, port)
    if gone:
        why = f"its liveliness token is gone, {port} with it"
    elif age_s is None:
        why = f"{port} never written"
    elif age_s < 0:
        why = f"{port}: no new sample since the first one"
    else:
        why = f"{port} stale for {age_s:.2f} s"
    return f"component lost: {component} ({why})"
