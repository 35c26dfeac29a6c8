"""Codels of the locomotion component: wheel velocity loops, odometry, the speed-command watchdog.

Every 5 ms the ``wheels`` task's cycle codel (:func:`wheel_loops`):

1. reads the wheel encoders through the platform driver and integrates odometry (differential
   drive, exact arcs, wheel radius ``r`` and half axle ``b`` of the model);
2. takes the platform speed ``(v, omega)`` to track: the ``Drive`` activity's while it runs,
   else the ``speed_cmd`` port's while it is fresh (a new sample within ``watchdog_s``) and
   its writer alive (codels/freshness.py), clamped to the limits, and moves the applied set-point ``(v_ref, omega_ref)`` towards it
   within the acceleration limits (a 120 kg platform accelerated harder makes its wheels slip:
   in the twin, steps of 0.4 m/s put 5-10 % errors on the heading odometry of an arc, 1 m/s^2
   none). Without a fresh command and outside Drive the wheels *halt*: the watchdog and Stop
   command zero at once, they do not ramp;
3. closes a velocity loop per wheel with a position correction: the wheel's reference angle
   integrates the commanded rate and the servo gets ``w* + k (ref - measured)``, so that the
   wheels do not creep under load and hold their position when the commanded speed is zero
   (the reference then stays put: the base stands still, as writing needs). While halted the
   reference follows the wheel and the servo gets zero: the platform brakes at the servos'
   torque limit and stays where it stopped, instead of rolling back to where the halt began.

Speeds: m/s, rad/s; wheel rates: rad/s, positive forward.
"""

from __future__ import annotations

import math

from codels.freshness import NEVER_S, is_obeyed, observe
from h2bis.drivers.faults import call_or_count
from genomz.model import Throw

PERIOD_S = 0.005
MAX_WHEEL_LAG_RAD = 0.2
"""How far a wheel's reference may run ahead of the wheel (a blocked wheel must not wind up)."""


def wrap_angle(a: float) -> float:
    """``a`` in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def odometry_step(x: float, y: float, theta: float, d_right_rad: float, d_left_rad: float,
                  radius_m: float, half_axle_m: float) -> tuple[float, float, float, float, float]:
    """Pose after the wheels turned by the given angles: ``(x, y, theta, ds, dtheta)``."""
    ds = radius_m * (d_right_rad + d_left_rad) / 2.0
    dtheta = radius_m * (d_right_rad - d_left_rad) / (2.0 * half_axle_m)
    half = dtheta / 2.0
    chord = ds * (math.sin(half) / half if abs(half) > 1e-9 else 1.0)  # an arc's chord, exactly
    heading = theta + half
    return x + chord * math.cos(heading), y + chord * math.sin(heading), wrap_angle(theta + dtheta), ds, dtheta


def wheel_rates(v_mps: float, omega_radps: float, radius_m: float, half_axle_m: float,
                max_wheel_rad_s: float) -> tuple[float, float]:
    """Wheel rates (right, left) for (v, omega), scaled down together to the wheel limit."""
    right = (v_mps + half_axle_m * omega_radps) / radius_m
    left = (v_mps - half_axle_m * omega_radps) / radius_m
    scale = max(1.0, abs(right) / max_wheel_rad_s, abs(left) / max_wheel_rad_s)
    return right / scale, left / scale


def clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def follow(ref: float, measured: float, rate: float, dt: float) -> float:
    """The reference angle advanced by ``rate * dt``, never more than MAX_WHEEL_LAG_RAD off."""
    return measured + clamp(ref + rate * dt - measured, MAX_WHEEL_LAG_RAD)


# -- the wheels task -------------------------------------------------------------------------

def wheel_loops(ids, port, driver, clock) -> None:
    """Encoders, odometry, command choice, wheel loops, odometry port."""
    now_s = clock.now_s()
    angles = call_or_count(ids, driver.platform.read_wheel_angles)
    if angles is None:
        call_or_count(ids, driver.platform.set_wheel_speeds, 0.0, 0.0)
        return
    _update_odometry(ids, angles)
    halted = not _update_setpoint(ids, port, now_s)
    right, left = wheel_rates(ids.v_ref_mps, ids.omega_ref_radps, ids.wheel_radius_m, ids.half_axle_m,
                              ids.max_wheel_rad_s)
    if halted:
        ids.ref_right_rad, ids.ref_left_rad = angles.right_rad, angles.left_rad
    else:
        ids.ref_right_rad = follow(ids.ref_right_rad, angles.right_rad, right, PERIOD_S)
        ids.ref_left_rad = follow(ids.ref_left_rad, angles.left_rad, left, PERIOD_S)
    k = ids.wheel_gain_per_s
    call_or_count(ids, driver.platform.set_wheel_speeds, right + k * (ids.ref_right_rad - angles.right_rad),
                  left + k * (ids.ref_left_rad - angles.left_rad))
    port.odometry.write({"x_m": ids.x_m, "y_m": ids.y_m, "theta_rad": ids.theta_rad,
                         "v_mps": ids.v_mps, "omega_radps": ids.omega_radps, "stamp_s": now_s})


def _update_odometry(ids, angles) -> None:
    if ids.encoders_stamp_s < 0.0:  # first reading: the wheel loops start from here
        ids.ref_right_rad, ids.ref_left_rad = angles.right_rad, angles.left_rad
    else:
        dt = angles.stamp_s - ids.encoders_stamp_s
        if dt <= 0.0:
            return  # the same reading again: nothing moved that we know of
        ids.x_m, ids.y_m, ids.theta_rad, ds, dtheta = odometry_step(
            ids.x_m, ids.y_m, ids.theta_rad, angles.right_rad - ids.right_rad,
            angles.left_rad - ids.left_rad, ids.wheel_radius_m, ids.half_axle_m)
        ids.v_mps, ids.omega_radps = ds / dt, dtheta / dt
    ids.right_rad, ids.left_rad, ids.encoders_stamp_s = angles.right_rad, angles.left_rad, angles.stamp_s


def _update_setpoint(ids, port, now_s: float) -> bool:
    """The speed set-point of this period; False when the wheels halt (no command to track)."""
    sample = port.speed_cmd.read()
    ids.speed_cmd_seq, ids.speed_cmd_seen_s = observe(sample, ids.speed_cmd_seq, ids.speed_cmd_seen_s, now_s)
    if ids.drive_active:
        v, omega = ids.drive_v_mps, ids.drive_omega_radps
    elif is_obeyed(port.speed_cmd, ids.speed_cmd_seen_s, now_s, ids.watchdog_s):
        v, omega = sample.value["v_mps"], sample.value["omega_radps"]
    else:
        ids.v_ref_mps = ids.omega_ref_radps = 0.0
        return False
    ids.v_ref_mps = ramp(ids.v_ref_mps, clamp(v, ids.max_v_mps), ids.max_accel_mps2 * PERIOD_S)
    ids.omega_ref_radps = ramp(ids.omega_ref_radps, clamp(omega, ids.max_omega_radps),
                               ids.max_alpha_radps2 * PERIOD_S)
    return True


def ramp(current: float, target: float, max_step: float) -> float:
    """``current`` moved towards ``target`` by at most ``max_step``."""
    return current + clamp(target - current, max_step)


# -- services ------------------------------------------------------------------------------

def stop(ids) -> None:
    """Halt now: end Drive and forget the speed command seen."""
    ids.drive_active = False
    ids.speed_cmd_seen_s = NEVER_S
    ids.v_ref_mps = ids.omega_ref_radps = 0.0


def drive_start(ids, input, local, clock) -> str:
    if abs(input.v_mps) > ids.max_v_mps or abs(input.omega_radps) > ids.max_omega_radps:
        raise Throw("out_of_limits", v_mps=input.v_mps, omega_radps=input.omega_radps,
                    max_v_mps=ids.max_v_mps, max_omega_radps=ids.max_omega_radps)
    ids.drive_v_mps, ids.drive_omega_radps, ids.drive_active = input.v_mps, input.omega_radps, True
    local.end_s = clock.now_s() + input.duration_s
    return "pause::drive"


def drive(ids, local, clock) -> str:
    """Hold the speed until the end time, then brake (within the acceleration limits)."""
    if clock.now_s() < local.end_s - 1e-9:
        return "pause::drive"
    ids.drive_v_mps = ids.drive_omega_radps = 0.0
    return "brake"


def brake(ids, output) -> str:
    if ids.v_ref_mps != 0.0 or ids.omega_ref_radps != 0.0:
        return "pause::brake"
    ids.drive_active = False
    output.x_m, output.y_m, output.theta_rad = ids.x_m, ids.y_m, ids.theta_rad
    return "ether"


def drive_stop(ids) -> str:
    ids.drive_active = False
    return "ether"
