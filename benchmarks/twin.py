"""Twin speed: physics steps per second and real-time factor with the pen pressing the board.

    .venv/bin/python benchmarks/twin.py [--seconds 2] [--repeats 5]

The robot stands in the writing pose with the pen pressed 0.5 mm into the board (ke = 1e4 N/m,
about 5 N), and every control tick does what a lockstep deployment does: command the wheels and
the joints (proportional loops on the encoders, holding the pose), read the wheel encoders, the
arm encoders and the F/T sensor, then tick the twin. Rows: the chosen physics rate (1 kHz), the
500 Hz alternative, and bare ``stepSimulation`` calls at 1 kHz (no sensors, no commands) to show
what the twin adds. Real-time factor = simulated time / wall time. Medians over repeats.
Prints one table, then one JSON object of the headline figures. Goal: real-time factor >= 5 at
the chosen rate.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from h2bis.board import BoardParams  # noqa: E402
from sim.twin import Twin, TwinParams  # noqa: E402

GOAL_RTF = 5.0
CHOSEN_RATE_HZ = 1000
WRITING_Q_ARM = (0.0, 0.4, 0.8, 0.0, math.pi / 2 - 1.2, 0.0)
PRESS_DEPTH_M = 0.0005
HOLD_GAIN_PER_S = 20.0


def pressing_twin(rate_hz: int) -> Twin:
    """A twin at ``rate_hz`` with the pen pressed PRESS_DEPTH_M into a 1e4 N/m board."""
    twin = Twin(TwinParams(physics_rate_hz=rate_hz, tick_substeps=rate_hz // 200,
                           initial_arm_q_rad=WRITING_Q_ARM))
    tip, _ = twin.true_pen_tip_pose()
    twin.place_board(replace(BoardParams(stiffness_n_per_m=1e4),
                             surface_center_m=(tip[0] - PRESS_DEPTH_M, tip[1], tip[2])))
    return twin


def control_tick(twin: Twin, q_hold: np.ndarray, wheels_hold: np.ndarray) -> None:
    """One lockstep tick: read every sensor, command every servo, step the physics."""
    wheels = twin.read_wheel_angles()
    joints = np.array(twin.read_joint_angles().angles_rad)
    twin.read_wrench()
    twin.set_wheel_speeds(*(-HOLD_GAIN_PER_S * (np.array([wheels.right_rad, wheels.left_rad]) - wheels_hold)))
    twin.set_joint_speeds(-HOLD_GAIN_PER_S * (joints - q_hold))
    twin.tick()


def run_twin(rate_hz: int, seconds: float) -> tuple[float, float]:
    """(physics steps per wall second, mean true contact force N) over ``seconds`` simulated."""
    twin = pressing_twin(rate_hz)
    try:
        q_hold = np.array(twin.read_joint_angles().angles_rad)
        first = twin.read_wheel_angles()
        wheels_hold = np.array([first.right_rad, first.left_rad])
        ticks = round(seconds * rate_hz / twin.params.tick_substeps)
        forces = []
        start = time.perf_counter()
        for _ in range(ticks):
            control_tick(twin, q_hold, wheels_hold)
            forces.append(twin.true_contact_force_n())
        wall_s = time.perf_counter() - start
        return twin.physics_steps / wall_s, float(np.mean(forces))
    finally:
        twin.close()


def run_bare(rate_hz: int, seconds: float) -> tuple[float, float]:
    """The same world, bare stepSimulation calls only (no sensors, commands or reads)."""
    twin = pressing_twin(rate_hz)
    try:
        client, steps = twin._client, round(seconds * rate_hz)
        start = time.perf_counter()
        for _ in range(steps):
            client.stepSimulation()
        wall_s = time.perf_counter() - start
        return steps / wall_s, twin.true_contact_force_n()
    finally:
        twin.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = {
        "twin, lockstep tick, 1 kHz": (run_twin, CHOSEN_RATE_HZ),
        "twin, lockstep tick, 500 Hz": (run_twin, 500),
        "bare stepSimulation, 1 kHz": (run_bare, CHOSEN_RATE_HZ),
    }
    print(f"{'scenario':<30}{'rate Hz':>8}{'steps/s':>10}{'RTF':>8}{'RTF/goal':>10}{'contact N':>11}")
    results = {}
    for name, (run, rate_hz) in rows.items():
        runs = [run(rate_hz, args.seconds) for _ in range(args.repeats)]
        steps_per_s = float(np.median([r[0] for r in runs]))
        rtf = steps_per_s / rate_hz
        force_n = float(np.median([r[1] for r in runs]))
        results[name] = (steps_per_s, rtf)
        print(f"{name:<30}{rate_hz:>8}{steps_per_s:>10.0f}{rtf:>8.2f}{rtf / GOAL_RTF:>10.2f}{force_n:>11.2f}")
    steps_per_s, rtf = results["twin, lockstep tick, 1 kHz"]
    print(json.dumps({"physics_rate_hz": CHOSEN_RATE_HZ, "steps_per_s": round(steps_per_s),
                      "real_time_factor": round(rtf, 2), "goal": GOAL_RTF,
                      "ratio_to_goal": round(rtf / GOAL_RTF, 2),
                      "bare_steps_per_s": round(results["bare stepSimulation, 1 kHz"][0])}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
