"""Cost of one period of the supervisor's control task, scheme by scheme, in one run.

    .venv/bin/python benchmarks/supervisor_step.py [--samples 3000]

Each scheme runs in closed loop against codels/supervisor/kinematic_world.py (a spring board), and
every period is timed in three parts: sensing (``Schemes.sense``: FK, J, Jbar), the scheme's step
(law, inverse, redundancy gradient, trajectory, monitors) and the telemetry (the three potentials'
values). Rows: median, 99th percentile and maximum in microseconds, and the share of the 10 ms
period the median whole uses. Prints one table and, last, one JSON object. Goal: the whole
period <= 1 ms at the 99th percentile (a tenth of the period).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codels.control import NOMINAL_WRITING_Q_ARM, configuration, kinematics  # noqa: E402
from codels.supervisor.kinematic_world import KinematicWorld  # noqa: E402
from codels.supervisor.schemes import (  # noqa: E402
    Board, Schemes, approach_step, lift_step, move_to_step, pen_facing_board, plan_approach,
    plan_lift, plan_move_to, plan_track, telemetry, track_step,
)

GOAL_P99_US = 1000.0
PERIOD_US = 10_000.0


def scenarios(schemes: Schemes):
    """(name, world, step function, plan factory) for each scheme, from a state it runs in."""
    q0 = configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM)
    pen_x = kinematics(schemes.robot, q0).xi[0, 3]
    free = Board(np.array([pen_x + 0.3, 0.0, 1.2]), np.array([-1.0, 0.0, 0.0]))
    pressed = Board(np.array([pen_x - 5e-4, 0.0, 1.2]), np.array([-1.0, 0.0, 0.0]))

    def move(w):
        return plan_move_to(w.sense(), pen_facing_board(free, [0.2, 0.1], 0.1), free, duration_s=1e3)

    def approach(w):
        return plan_approach(w.sense(), free, speed_mps=1e-4, max_distance_m=1.0)

    def track(w):
        here = pressed.coordinates(w.sense().kin.xi[:3, 3])
        return plan_track(w.sense(), pressed, np.array([here, here + [-0.5, 0.0]]), speed_mps=1e-3)

    def lift(w):
        return plan_lift(w.sense(), pressed, distance_m=0.5, speed_mps=1e-3)

    return [("move_to", free, move_to_step, move), ("approach", free, approach_step, approach),
            ("track", pressed, track_step, track), ("lift", pressed, lift_step, lift)]


def time_scheme(schemes: Schemes, board: Board, step_fn, make_plan, samples: int) -> np.ndarray:
    """(samples, 3) durations in ns: sense, step, telemetry."""
    world = KinematicWorld(schemes, configuration(0.0, 0.0, 0.0, NOMINAL_WRITING_Q_ARM), board)
    plan = make_plan(world)
    out = np.empty((samples, 3))
    for i in range(samples):
        truth = world.sense()
        t0 = time.perf_counter_ns()
        sense = schemes.sense(truth.t_s, truth.kin.q[:2].tolist() + [float(np.arctan2(truth.kin.q[3], truth.kin.q[2]))],
                              truth.kin.q[4:], truth.wrench)
        t1 = time.perf_counter_ns()
        step = step_fn(schemes, plan, sense)
        t2 = time.perf_counter_ns()
        telemetry(schemes, step.scheme, sense, board, step.xi_desired, step.f_desired)
        t3 = time.perf_counter_ns()
        out[i] = (t1 - t0, t2 - t1, t3 - t2)
        world.apply(step.u)
        plan = step.plan
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=3000)
    args = parser.parse_args()
    schemes = Schemes()
    rows = {}
    print(f"{'scheme':<10} {'part':<10} {'median us':>10} {'p99 us':>10} {'max us':>10}")
    for name, board, step_fn, make_plan in scenarios(schemes):
        ns = time_scheme(schemes, board, step_fn, make_plan, args.samples)
        parts = {"sense": ns[:, 0], "step": ns[:, 1], "telemetry": ns[:, 2], "whole": ns.sum(axis=1)}
        rows[name] = {}
        for part, values in parts.items():
            us = values / 1e3
            median, p99, worst = np.median(us), np.percentile(us, 99), us.max()
            rows[name][part] = {"median_us": round(float(median), 1), "p99_us": round(float(p99), 1),
                                "max_us": round(float(worst), 1)}
            print(f"{name:<10} {part:<10} {median:>10.1f} {p99:>10.1f} {worst:>10.1f}")
    print()
    ok = True
    for name, parts in rows.items():
        whole = parts["whole"]
        share = whole["median_us"] / PERIOD_US
        passed = whole["p99_us"] <= GOAL_P99_US
        ok &= passed
        print(f"{name:<10} whole period: median {share:.1%} of 10 ms, p99 {whole['p99_us']:.0f} us "
              f"(goal <= {GOAL_P99_US:.0f}): {'ok' if passed else 'MISSED'}")
    print(json.dumps({"samples": args.samples, "rows": rows, "goal_p99_us": GOAL_P99_US, "ok": ok}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
