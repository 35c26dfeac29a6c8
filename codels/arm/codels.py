"""Codels of the arm component: joint velocity loops, joint state, the joint-command watchdog.

Every 5 ms the ``joints`` task's cycle codel (:func:`joint_loops`):

1. reads the six joint encoders through the arm driver; ``dq`` is their difference over the
   encoder stamps;
2. takes the joint speeds to track, ``dq*``: the ``MoveJoints`` motion while it runs (a
   quintic profile from the start configuration to the goal, each joint within its speed
   limit), else the ``joint_speed_cmd`` port's while it is fresh (a new sample within
   ``watchdog_s``) and its writer alive (codels/freshness.py), else zero; clamped to the
   speed limits, and to zero outwards at a joint limit;
3. closes a velocity loop per joint with a position correction, ``dq* + kp (q_ref - q)``, where
   the reference ``q_ref`` integrates ``dq*`` (or follows the profile): PyBullet's velocity
   servos creep under gravity and contact loads, the encoders do not, so the arm holds its
   configuration when ``dq* = 0``. ``q_ref`` never leads ``q`` by more than
   ``max_lag_rad`` (a blocked joint, such as the pen on the board, must not wind up).

Angles in rad, speeds in rad/s, joints j1..j6.
"""

from __future__ import annotations

import numpy as np

from codels.freshness import NEVER_S, is_obeyed, observe
from h2bis.drivers.faults import call_or_count
from genomz.model import Throw

PERIOD_S = 0.005
JOINTS = 6
QUINTIC_PEAK_SPEED = 1.875
"""Peak of the derivative of the quintic 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]."""
MIN_MOVE_S = 0.05


def quintic(tau: float) -> tuple[float, float]:
    """The smooth 0 -> 1 profile and its derivative at ``tau`` in [0, 1] (clamped)."""
    t = min(max(tau, 0.0), 1.0)
    return t**3 * (10 - 15 * t + 6 * t * t), 30 * t * t * (1 - t) ** 2


def move_duration_s(q_from: np.ndarray, q_to: np.ndarray, dq_max: np.ndarray, speed_ratio: float) -> float:
    """The time the slowest joint needs at ``speed_ratio`` of its limit (quintic profile)."""
    return max(MIN_MOVE_S, float(np.max(np.abs(q_to - q_from) / (dq_max * speed_ratio))) * QUINTIC_PEAK_SPEED)


def limited(dq: np.ndarray, q_ref: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
            dq_max: np.ndarray) -> np.ndarray:
    """Speeds clamped to their limits, and to zero where they push a joint past its limits."""
    dq = np.clip(dq, -dq_max, dq_max)
    return np.where(((q_ref <= q_min) & (dq < 0)) | ((q_ref >= q_max) & (dq > 0)), 0.0, dq)


# -- the joints task -------------------------------------------------------------------------

def joint_loops(ids, port, driver, clock) -> None:
    """Encoders, joint state, set-point choice, joint loops."""
    now_s = clock.now_s()
    reading = call_or_count(ids, driver.arm.read_joint_angles)
    if reading is None:
        call_or_count(ids, driver.arm.set_joint_speeds, [0.0] * JOINTS)
        return
    q = np.array(reading.angles_rad)
    _update_state(ids, q, reading.stamp_s)
    dq_star, q_ref = _setpoint(ids, port, q, now_s)
    ids.q_ref_rad = q_ref.tolist()
    speeds = np.clip(dq_star + ids.kp_per_s * (q_ref - q), -np.array(ids.dq_max_radps),
                     np.array(ids.dq_max_radps))
    call_or_count(ids, driver.arm.set_joint_speeds, speeds.tolist())
    port.joint_state.write({"q_rad": ids.q_rad, "dq_radps": ids.dq_radps, "stamp_s": now_s})


def _update_state(ids, q: np.ndarray, stamp_s: float) -> None:
    if ids.encoders_stamp_s < 0.0:  # first reading: hold the arm where it is
        ids.q_ref_rad = q.tolist()
    elif stamp_s > ids.encoders_stamp_s:
        ids.dq_radps = ((q - np.array(ids.q_rad)) / (stamp_s - ids.encoders_stamp_s)).tolist()
    ids.q_rad, ids.encoders_stamp_s = q.tolist(), stamp_s


def _setpoint(ids, port, q: np.ndarray, now_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(dq*, q_ref)`` of this period."""
    sample = port.joint_speed_cmd.read()
    ids.joint_speed_cmd_seq, ids.joint_speed_cmd_seen_s = observe(
        sample, ids.joint_speed_cmd_seq, ids.joint_speed_cmd_seen_s, now_s)
    q_min, q_max, dq_max = (np.array(v) for v in (ids.q_min_rad, ids.q_max_rad, ids.dq_max_radps))
    q_ref = np.array(ids.q_ref_rad)
    if ids.move_active:
        start, goal = np.array(ids.move_from_rad), np.array(ids.move_to_rad)
        s, ds = quintic((now_s - ids.move_t0_s) / ids.move_duration_s)
        return (goal - start) * ds / ids.move_duration_s, start + (goal - start) * s
    if is_obeyed(port.joint_speed_cmd, ids.joint_speed_cmd_seen_s, now_s, ids.watchdog_s):
        dq_star = limited(np.array(sample.value["dq_radps"]), q_ref, q_min, q_max, dq_max)
    else:
        dq_star = np.zeros(JOINTS)
    lag = ids.max_lag_rad
    q_ref = np.clip(np.clip(q_ref + dq_star * PERIOD_S, q - lag, q + lag), q_min, q_max)
    return dq_star, q_ref


# -- services ------------------------------------------------------------------------------

def stop(ids) -> None:
    """Stop where the arm is: end MoveJoints, forget the speed command seen, hold ``q``."""
    ids.move_active = False
    ids.joint_speed_cmd_seen_s = NEVER_S
    ids.q_ref_rad = list(ids.q_rad)


def check_joint_limits(input) -> None:
    """SetJointLimits: each lower limit below its upper limit."""
    for j, (low, high) in enumerate(zip(input.q_min_rad, input.q_max_rad)):
        if not low < high:
            raise Throw("bad_limits", joint=j + 1, q_min_rad=low, q_max_rad=high)


def move_start(ids, input, clock) -> str:
    goal = np.array(input.q_rad)
    q_min, q_max = np.array(ids.q_min_rad), np.array(ids.q_max_rad)
    outside = np.flatnonzero((goal < q_min) | (goal > q_max))
    if outside.size:
        j = int(outside[0])
        raise Throw("out_of_limits", joint=j + 1, q_rad=float(goal[j]), q_min_rad=float(q_min[j]),
                    q_max_rad=float(q_max[j]))
    if ids.encoders_stamp_s < 0.0:
        raise Throw("no_encoders")
    start = np.array(ids.q_ref_rad)
    ids.move_from_rad, ids.move_to_rad = start.tolist(), goal.tolist()
    ids.move_duration_s = move_duration_s(start, goal, np.array(ids.dq_max_radps), input.speed_ratio)
    ids.move_t0_s = clock.now_s()
    ids.move_active = True
    return "pause::track"


def move_track(ids, input, output, clock) -> str:
    """Wait for the profile to end and the joints to settle on the goal."""
    elapsed_s = clock.now_s() - ids.move_t0_s
    error = float(np.max(np.abs(np.array(ids.q_rad) - np.array(ids.move_to_rad))))
    if elapsed_s >= ids.move_duration_s and error <= input.tolerance_rad:
        ids.move_active = False
        ids.q_ref_rad = list(ids.move_to_rad)
        output.q_rad, output.duration_s = list(ids.q_rad), elapsed_s
        return "ether"
    if elapsed_s > ids.move_duration_s + input.settle_timeout_s:
        ids.move_active = False
        ids.q_ref_rad = list(ids.move_to_rad)
        raise Throw("not_reached", error_rad=error)
    return "pause::track"


def move_stop(ids) -> str:
    """Interrupted: hold the reference where the profile was."""
    ids.move_active = False
    return "ether"
