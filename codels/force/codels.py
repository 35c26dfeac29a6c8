"""Codels of the force component: the wrist F/T signal made into the pen's force on the world.

Every 10 ms the ``sensor`` task's cycle codel (:func:`acquire`) takes the latest raw sample
through the force-sensor driver and, when it is a new one:

1. computes the sensor's orientation in the world from the arm's ``joint_state`` and the
   platform heading (``odometry``; heading 0 until odometry is written) with the Pinocchio
   model of ``codels/control``;
2. removes the tool's weight (mass and centre of mass of everything past the sensor, from the
   URDF: ``tool_mass_kg``, ``tool_com_m``), then the bias (``Calibrate``, or ``SetBias``);
3. low-pass filters the result (first order, ``cutoff_hz``);
4. expresses it at the pen tip, in the world frame, as the wrench the pen exerts on its
   environment (the opposite of the contact load the sensor feels), and writes ``wrench``.

The sensor's measurement frame is taken to be the URDF's ``ft_sensor`` frame (the twin's
default mounting). Forces in N, torques in N·m.
"""

from __future__ import annotations

import functools
import math

from typing import TYPE_CHECKING

import numpy as np

from h2bis.drivers.faults import call_or_count
from genomz.model import Throw

if TYPE_CHECKING:
    from codels.control.model import MobileManipulator

# codels.control (Pinocchio) is imported where it is used: components/force.py imports this
# module, and a declaration loads no heavy library.

PERIOD_S = 0.01
GRAVITY_M_S2 = 9.81
TOOL_FRAMES = ("ft_sensor_joint", "pen_tip_joint")
"""Pinocchio frames that carry the inertias of the links past the sensor (ft_sensor, pen_tip)."""
MOVING_JOINT_RADPS = 0.05
"""Above this joint speed (or the platform speeds below) the arm is not at rest for Calibrate."""
MOVING_BASE_MPS = 0.01
MOVING_BASE_RADPS = 0.02


@functools.cache
def robot() -> MobileManipulator:
    from codels.control.model import load_h2bis
    return load_h2bis()


def tool_inertia(model: MobileManipulator) -> tuple[float, list[float]]:
    """Mass (kg) past the sensor and its centre of mass in the sensor frame (m), from the URDF."""
    frames = model.model.frames
    sensor = frames[model.sensor_frame].placement
    mass, moment = 0.0, np.zeros(3)
    for name in TOOL_FRAMES:
        frame = frames[model.model.getFrameId(name)]
        com_in_sensor = sensor.actInv(frame.placement.act(frame.inertia.lever))
        mass += frame.inertia.mass
        moment += frame.inertia.mass * com_in_sensor
    return mass, (moment / mass).tolist()


def pen_offset_m(model: MobileManipulator) -> list[float]:
    """The pen tip's position in the sensor frame, m."""
    from codels.control.model import PEN_FRAME
    frames = model.model.frames
    sensor, pen = frames[model.sensor_frame].placement, frames[model.model.getFrameId(PEN_FRAME)].placement
    return (sensor.actInv(pen).translation).tolist()


def sensor_rotation(q_arm: list[float], theta_rad: float) -> np.ndarray:
    """The sensor frame's orientation in the world (3x3)."""
    from codels.control.kinematics import frame_pose
    from codels.control.model import configuration
    model = robot()
    return frame_pose(model, configuration(0.0, 0.0, theta_rad, np.array(q_arm)), model.sensor_frame)[:3, :3]


def weight_wrench(rotation: np.ndarray, mass_kg: float, com_m: list[float]) -> np.ndarray:
    """The tool's weight as the sensor feels it: [f; moment about the sensor origin], sensor frame."""
    from codels.control.vec3 import cross3
    force = rotation.T @ np.array([0.0, 0.0, -GRAVITY_M_S2 * mass_kg])
    return np.concatenate((force, cross3(com_m, force)))


def lowpass(previous: np.ndarray, sample: np.ndarray, cutoff_hz: float, dt_s: float) -> np.ndarray:
    """One step of a first-order low-pass filter of cut-off ``cutoff_hz``."""
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)
    return previous + alpha * (sample - previous)


def pen_wrench_world(rotation: np.ndarray, contact: np.ndarray, pen_m: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """The wrench the pen exerts on the world, at the pen tip, world frame, from the contact
    load the sensor feels (sensor frame, moment about the sensor origin)."""
    from codels.control.vec3 import cross3
    force, torque = contact[:3], contact[3:]
    torque_at_tip = torque - cross3(pen_m, force)
    return -(rotation @ force), -(rotation @ torque_at_tip)


def _at_rest(joints: dict, odometry: dict | None) -> bool:
    if max(abs(v) for v in joints["dq_radps"]) > MOVING_JOINT_RADPS:
        return False
    return odometry is None or (abs(odometry["v_mps"]) <= MOVING_BASE_MPS
                                and abs(odometry["omega_radps"]) <= MOVING_BASE_RADPS)


# -- the sensor task -------------------------------------------------------------------------

def acquire(ids, port, driver, clock) -> None:
    """One new F/T sample, unbiased, compensated, filtered, at the pen tip in the world."""
    raw = call_or_count(ids, driver.sensor.read_wrench)
    joints, odometry = port.joint_state.read(), port.odometry.read()
    if raw is None or raw.stamp_s == ids.ft_stamp_s or joints is None:
        return  # nothing new, or the arm's pose is still unknown
    odometry = None if odometry is None else odometry.value
    rotation = sensor_rotation(joints.value["q_rad"], 0.0 if odometry is None else odometry["theta_rad"])
    unbiased = np.array(raw.force_n + raw.torque_nm) - weight_wrench(rotation, ids.tool_mass_kg, ids.tool_com_m)
    contact = unbiased - np.array(ids.bias_force_n + ids.bias_torque_nm)
    if ids.samples == 0 or ids.ft_stamp_s < 0.0:
        filtered = contact
    else:
        filtered = lowpass(np.array(ids.filtered), contact, ids.cutoff_hz, raw.stamp_s - ids.ft_stamp_s)
    ids.filtered, ids.unbiased, ids.ft_stamp_s = filtered.tolist(), unbiased.tolist(), raw.stamp_s
    ids.at_rest = _at_rest(joints.value, odometry)
    ids.samples = ids.samples + 1
    force, torque = pen_wrench_world(rotation, filtered, ids.pen_offset_m)
    port.wrench.write({"force_n": force.tolist(), "torque_nm": torque.tolist(), "stamp_s": clock.now_s()})


# -- services ------------------------------------------------------------------------------

def calibrate_start(ids, input, local, clock) -> str:
    local.end_s = clock.now_s() + input.duration_s
    local.sums = [0.0] * 6
    local.count = 0
    local.last_sample = ids.samples
    return "pause::collect"


def calibrate_collect(ids, local, output, clock) -> str:
    """Average the weight-compensated samples; the arm and the platform must stay at rest."""
    if ids.samples != local.last_sample:
        if not ids.at_rest:
            raise Throw("moving")
        local.sums = (np.array(local.sums) + np.array(ids.unbiased)).tolist()
        local.count, local.last_sample = local.count + 1, ids.samples
    if clock.now_s() < local.end_s - 1e-9:
        return "pause::collect"
    if local.count == 0:
        raise Throw("no_samples")
    bias = np.array(local.sums) / local.count
    ids.bias_force_n, ids.bias_torque_nm = bias[:3].tolist(), bias[3:].tolist()
    ids.samples = 0  # restart the filter from the first unbiased sample
    output.bias_force_n, output.bias_torque_nm, output.samples = ids.bias_force_n, ids.bias_torque_nm, local.count
    return "ether"
