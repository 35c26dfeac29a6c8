"""Cost of one operational control step (codels.control), law by law, in one run.

    .venv/bin/python benchmarks/control_step.py [--samples 5000]

Each row times one call, sample by sample (time.perf_counter_ns, garbage collector left on, as
in the supervisor's task; rows interleaved by chunks of 50 calls), over configurations
scattered around the writing pose: the pen kinematics (FK, J, Jbar), the inverse [7] with its projector (the 6x6 damped solve used by the
laws, and the np.linalg.pinv route for comparison), each redundancy term [11] (gradient + z),
the hybrid law [12]-[17] alone, and the full steps (kinematics + inverse + redundancy + law)
of [9] and of [12]-[17], with and without the impact potential. Prints one table and, last,
one JSON object. Goals: full hybrid step with redundancy <= 100 us median, with the impact
potential <= 150 us median.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from codels.control import (  # noqa: E402
    NOMINAL_WRITING_Q_ARM,
    WRITING_SELECTION,
    OperationalController,
    board_distance,
    board_line,
    configuration,
    contact_frame,
    hybrid_control,
    impact_potential,
    kinematics,
    load_h2bis,
    manipulability,
    null_space_projector,
    pen_pose,
    redundancy_term,
)

GOALS_US = {"hybrid step + manipulability": 100.0, "hybrid step + impact": 150.0}
BOARD_NORMAL = np.array([-1.0, 0.0, 0.0])


class PinvController(OperationalController):
    """The same laws with [7] computed through an SVD: ``M^-1/2 pinv(Jbar M^-1/2)``."""

    def inverse_and_projector(self, kin):
        root = np.sqrt(np.diag(self.mx_inverse))
        Jbar_inverse = root[:, None] * np.linalg.pinv(kin.Jbar * root)
        return Jbar_inverse, null_space_projector(kin.Jbar, Jbar_inverse)


def time_rows(
    rows: dict[str, Callable[[int], object]], samples: int, chunk: int = 50
) -> dict[str, np.ndarray]:
    """Durations (us) of ``samples`` calls ``fn(i)`` of each row, after a warm-up.

    Rows take turns by chunks of calls, so that a change of machine load weighs on all alike.
    """
    for fn in rows.values():
        for i in range(chunk):
            fn(i)
    durations = {name: np.empty(samples) for name in rows}
    for first in range(0, samples, chunk):
        for name, fn in rows.items():
            for i in range(first, min(first + chunk, samples)):
                start = time.perf_counter_ns()
                fn(i)
                durations[name][i] = (time.perf_counter_ns() - start) / 1e3
    return durations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=5000)
    args = parser.parse_args()

    robot = load_h2bis()
    rng = np.random.default_rng(0)
    writing_q = configuration(0.3, -0.2, 0.4, NOMINAL_WRITING_Q_ARM)
    steps = rng.normal(scale=0.05, size=(64, robot.model.nv))
    qs = [pin.integrate(robot.model, writing_q, step) for step in steps]
    kins = [kinematics(robot, q) for q in qs]
    controller, pinv_controller = OperationalController(robot), PinvController(robot)
    for kin in kins:  # both routes compute the same inverse
        np.testing.assert_allclose(
            controller.inverse_and_projector(kin)[0], pinv_controller.inverse_and_projector(kin)[0], atol=1e-9
        )

    target = pen_pose(robot, writing_q)
    speed = np.array([0.0, 0.04, 0.0, 0.0, 0.0, 0.0])
    force, force_desired = np.array([4.0, 0.1, 0.0, 0.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    rotation = contact_frame(BOARD_NORMAL)
    line = board_line(np.array([1.5, 0.0]), BOARD_NORMAL[:2])
    potentials = {
        "manipulability": partial(manipulability, robot),
        "impact": partial(impact_potential, robot, normal=BOARD_NORMAL),
        "board distance": lambda kin: board_distance(kin.q, line),
    }
    inverse, projector = controller.inverse_and_projector(kins[0])
    n = len(qs)

    def hybrid_step(ctl, potential):
        return lambda i: ctl.hybrid_step(
            kinematics(robot, qs[i % n]), target, speed, force, force_desired, rotation, potential=potential
        )

    rows: dict[str, Callable[[int], object]] = {
        "kinematics (FK, J, Jbar)": lambda i: kinematics(robot, qs[i % n]),
        "inverse [7] + projector, 6x6 solve": lambda i: controller.inverse_and_projector(kins[i % n]),
        "inverse [7] + projector, np.linalg.pinv": (
            lambda i: pinv_controller.inverse_and_projector(kins[i % n])
        ),
        **{
            f"redundancy [11]: {name}": (
                lambda i, p=p: redundancy_term(robot.T_pinv, -p(kins[i % n]).gradient, controller.W_grad)
            )
            for name, p in potentials.items()
        },
        "hybrid law [12]-[17] alone": lambda i: hybrid_control(
            inverse, projector, rotation, WRITING_SELECTION, speed, speed, np.zeros(8)
        ),
        "kinematic step [9] + manipulability": lambda i: controller.kinematic_step(
            kinematics(robot, qs[i % n]), target, speed, potentials["manipulability"]
        ),
        "kinematic step [9] + impact": lambda i: controller.kinematic_step(
            kinematics(robot, qs[i % n]), target, speed, potentials["impact"]
        ),
        "hybrid step, no redundancy": hybrid_step(controller, None),
        "hybrid step + board distance": hybrid_step(controller, potentials["board distance"]),
        "hybrid step + manipulability": hybrid_step(controller, potentials["manipulability"]),
        "hybrid step + impact": hybrid_step(controller, potentials["impact"]),
        "hybrid step + manipulability (pinv)": hybrid_step(pinv_controller, potentials["manipulability"]),
        "hybrid step + impact (pinv)": hybrid_step(pinv_controller, potentials["impact"]),
    }
    stats = {
        name: (float(np.median(durations)), float(np.percentile(durations, 99)))
        for name, durations in time_rows(rows, args.samples).items()
    }

    width = max(map(len, rows))
    print(f"{'step':<{width}}  {'median us':>9}  {'p99 us':>8}  {'goal us':>7}  {'median/goal':>11}")
    for name, (median, p99) in stats.items():
        goal = GOALS_US.get(name)
        goal_text, ratio_text = (f"{goal:.0f}", f"{median / goal:.2f}") if goal else ("", "")
        print(f"{name:<{width}}  {median:9.1f}  {p99:8.1f}  {goal_text:>7}  {ratio_text:>11}")
    manip, impact = stats["hybrid step + manipulability"], stats["hybrid step + impact"]
    manip_goal, impact_goal = GOALS_US["hybrid step + manipulability"], GOALS_US["hybrid step + impact"]
    print(
        json.dumps(
            {
                "samples": args.samples,
                "hybrid_manipulability_median_us": round(manip[0], 1),
                "hybrid_manipulability_p99_us": round(manip[1], 1),
                "hybrid_impact_median_us": round(impact[0], 1),
                "hybrid_impact_p99_us": round(impact[1], 1),
                "ratio_hybrid_manipulability_to_goal": round(manip[0] / manip_goal, 2),
                "ratio_hybrid_impact_to_goal": round(impact[0] / impact_goal, 2),
                "inverse_pinv_over_solve": round(
                    stats["inverse [7] + projector, np.linalg.pinv"][0]
                    / stats["inverse [7] + projector, 6x6 solve"][0],
                    2,
                ),
            }
        )
    )


if __name__ == "__main__":
    main()
