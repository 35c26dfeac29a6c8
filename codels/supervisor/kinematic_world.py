"""A kinematic stand-in for the twin, for closed-loop runs of the supervisor's schemes (tests, benchmarks, mission).

The robot moves exactly as commanded (``codels.control.integrate`` of ``u`` over each control
period, optionally ``lag_periods`` late, as the actuator loops and the sensor pipeline are), and
the board is a spring: the pen presses it with ``ke * penetration`` along the normal. Sensing is
exact. Any scheme step runs against it through :meth:`KinematicWorld.run`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from codels.control import integrate, kinematics
from codels.supervisor.schemes import Board, SchemeFault, Schemes, Sense, Step, ZERO_U

PERIOD_S = 0.01


@dataclass
class Trace:
    """What a run went through, one row per control period."""

    t_s: list[float] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    pen_m: list[np.ndarray] = field(default_factory=list)
    force_n: list[float] = field(default_factory=list)
    steps: list[Step] = field(default_factory=list)

    def base_xy(self) -> np.ndarray:
        return np.array([q[:2] for q in self.q])


class KinematicWorld:
    def __init__(self, schemes: Schemes, q: np.ndarray, board: Board, ke_n_per_m: float = 1e4,
                 lag_periods: int = 0, t_s: float = 0.0):
        self.schemes, self.q, self.board, self.ke = schemes, np.array(q, float), board, ke_n_per_m
        self.t_s = t_s
        self._pending = deque([ZERO_U.copy()] * lag_periods)

    def normal_force_n(self, pen_m: np.ndarray) -> float:
        return self.ke * max(-self.board.signed_distance_m(pen_m), 0.0)

    def sense(self) -> Sense:
        kin = kinematics(self.schemes.robot, self.q)
        force = -self.board.normal * self.normal_force_n(kin.xi[:3, 3])  # the pen pushes into it
        return Sense(self.t_s, kin, np.concatenate((force, np.zeros(3))))

    def apply(self, u: np.ndarray) -> None:
        self._pending.append(np.array(u, float))
        self.q = integrate(self.schemes.robot, self.q, self._pending.popleft(), PERIOD_S)
        self.t_s = round(self.t_s + PERIOD_S, 9)

    def run(self, step_fn, plan, max_s: float, trace: Trace | None = None):
        """Step ``plan`` until done (returns the last step) or ``max_s``; a :class:`SchemeFault`
        propagates after zero commands, as the supervisor's codels do."""
        trace = trace if trace is not None else Trace()
        for _ in range(int(round(max_s / PERIOD_S))):
            sense = self.sense()
            try:
                step = step_fn(self.schemes, plan, sense)
            except SchemeFault:
                self.apply(ZERO_U)
                raise
            trace.t_s.append(sense.t_s)
            trace.q.append(sense.kin.q)
            trace.pen_m.append(sense.kin.xi[:3, 3].copy())
            trace.force_n.append(float(self.board.contact_wrench(sense.wrench)[0]))
            trace.steps.append(step)
            self.apply(step.u)
            plan = step.plan
            if step.done:
                return step, trace
        raise AssertionError(f"not done after {max_s} s")
