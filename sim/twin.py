"""The H2bis twin: a PyBullet world (DIRECT mode) with the robot of ``h2bis/description/h2bis.urdf`` and a
compliant blackboard, advanced only by explicit calls.

Time. The world advances only in :meth:`Twin.step` (n physics steps) or :meth:`Twin.tick`
(one control tick = ``TwinParams.tick_substeps`` physics steps, unless paused). There are no
threads and no wall clock: simulated time is ``physics_steps / physics_rate_hz``, exactly. A
runtime drives it either in lockstep (step as soon as every component has reported the tick
done) or in real time (tick at the wall-clock period).

Physics rate: 1 kHz by default. The contact with the board is a spring-damper (stiffness
3e3–1e4 N/m); with the arm's effective mass at the pen (about 1–3 kg) its period is
60–200 ms, so 1 ms steps resolve it with 60+ steps per period and keep the steady force within
about 1 % of ``k * depth`` (2 ms: 3 %; fewer solver iterations: up to 20 %); it is also the
common multiple of the rates of the components (actuator loops 5 ms = 5 steps, F/T 100 Hz = 10
steps). At 1 kHz PyBullet steps the robot pressing the board about 10x faster than real time
here (``benchmarks/twin.py``).

Actuators are PyBullet velocity servos (``VELOCITY_CONTROL``) whose maximum torque is the URDF
joint ``effort``; commands are clamped to the URDF ``velocity`` limits. The casters are fixed
spheres made frictionless; the wheels have the ground friction of ``TwinParams``.

Sensors (:mod:`sim.sensors`): wheel encoders with odometry errors, updated every physics step;
arm encoders; the wrist F/T sensor, sampled every 1/sample_rate_hz s (sample-and-hold). The
F/T sample is the wrench that the tool (everything past the sensor: ``ft_sensor`` body and
pen) exerts on the sensor, in the sensor's frame, about its origin: at rest it is the tool's
weight; pressing the pen (z out of the pen) on the board adds about ``-F`` on ``fz``. Nothing
is subtracted; bias and noise are added.

Ground truth (``true_*`` methods) is for evaluation and tests only: components must use the
sensors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from h2bis.board import BoardParams
from h2bis.description import urdf_path
from h2bis.drivers.arm import JointAngles
from h2bis.drivers.force_sensor import WrenchSample
from h2bis.drivers.platform import WheelAngles
from sim.board import create_board
from sim.bullet import BoundClient
from sim.sensors import (ArmEncoderParams, ForceSensorParams, ForceTorqueSensor,
                         OdometryErrorParams, WheelEncoderParams, WheelOdometrySensor, quantized,
                         wrench_transform)

URDF_PATH = urdf_path()
WHEEL_JOINTS = ("wheel_right_joint", "wheel_left_joint")
ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6")
CASTER_LINKS = ("caster_front_link", "caster_rear_link")
FT_SENSOR_JOINT = "ft_sensor_joint"
PEN_TIP_LINK = "pen_tip"
GRAVITY_M_S2 = 9.81
WHEEL_RADIUS_M = 0.10  # base_link sits at wheel-axis height (h2bis/description/h2bis.urdf)


@dataclass(frozen=True)
class TwinParams:
    """Everything the twin is made of; every field is a documented default.

    ``initial_base_pose`` is (x m, y m, yaw rad) of ``base_link`` on the ground;
    ``settle_steps`` physics steps run at construction and reset, before t = 0, so that the
    robot rests on its wheels when time starts (the arm holds its initial angles meanwhile).
    """

    physics_rate_hz: int = 1000
    tick_substeps: int = 5
    solver_iterations: int = 50
    seed: int = 0
    initial_base_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_arm_q_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    settle_steps: int = 200
    board: BoardParams = BoardParams()
    wheel_friction: float = 1.0
    wheel_encoders: WheelEncoderParams = WheelEncoderParams()
    odometry_errors: OdometryErrorParams = OdometryErrorParams()
    arm_encoders: ArmEncoderParams = ArmEncoderParams()
    force_sensor: ForceSensorParams = ForceSensorParams()
    urdf_path: Path = URDF_PATH

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / self.physics_rate_hz

    @property
    def ft_period_steps(self) -> int:
        """Physics steps between two F/T samples."""
        steps = self.physics_rate_hz / self.force_sensor.sample_rate_hz
        if steps != int(steps):
            raise ValueError("the F/T sample rate must divide the physics rate")
        return int(steps)


@dataclass(frozen=True)
class _Servo:
    """One velocity-servoed joint: PyBullet index, speed limit rad/s, torque limit N·m."""

    index: int
    max_speed_rad_s: float
    max_effort_nm: float


@dataclass
class _RobotIndex:
    """PyBullet indices of what the twin uses, looked up by URDF name."""

    body: int
    wheels: list[_Servo] = field(default_factory=list)
    arm: list[_Servo] = field(default_factory=list)
    ft_joint: int = -1
    pen_tip: int = -1
    casters: list[int] = field(default_factory=list)


class Twin:
    """The H2bis twin. Construct, then alternate commands, :meth:`step`, and sensor reads."""

    def __init__(self, params: TwinParams = TwinParams()) -> None:
        self._ft_period_steps = params.ft_period_steps  # validates the rates first
        self.params = params
        self.board = params.board
        self.paused = False
        self._client = BoundClient(connection_mode=pybullet.DIRECT)
        self._build_world(params.initial_base_pose, params.initial_arm_q_rad)

    # -- life cycle -----------------------------------------------------------------------

    def reset(self, base_pose: Sequence[float] | None = None,
              arm_q_rad: Sequence[float] | None = None) -> None:
        """Rebuild the world as at construction (time 0, zero commands, sensors reseeded).

        The robot starts at ``base_pose`` (x, y, yaw) and ``arm_q_rad``, by default the
        initial ones of the parameters; the board stays where it was last placed.
        """
        self._client.resetSimulation()
        self._build_world(self.params.initial_base_pose if base_pose is None else base_pose,
                          self.params.initial_arm_q_rad if arm_q_rad is None else arm_q_rad)

    def close(self) -> None:
        """Disconnect from PyBullet; the twin is unusable afterwards."""
        self._client.disconnect()

    def __enter__(self) -> Twin:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def place_board(self, board: BoardParams) -> None:
        """Replace the board by ``board`` (pose, size, stiffness, damping, friction), now."""
        self._client.removeBody(self._board_body)
        self.board = board
        self._board_body = create_board(self._client, board)

    # -- time -----------------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulated time since construction or reset, s (physics steps / physics rate)."""
        return self.physics_steps / self.params.physics_rate_hz

    def step(self, n_substeps: int = 1) -> float:
        """Advance exactly ``n_substeps`` physics steps (paused or not); returns ``time_s``."""
        for _ in range(n_substeps):
            self._client.stepSimulation()
            self.physics_steps += 1
            self._sense()
        return self.time_s

    def tick(self) -> bool:
        """One control tick (``tick_substeps`` physics steps) unless paused; True if it stepped."""
        if self.paused:
            return False
        self.step(self.params.tick_substeps)
        return True

    def pause(self) -> None:
        """Make :meth:`tick` a no-op until :meth:`resume` (:meth:`step` still steps)."""
        self.paused = True

    def resume(self) -> None:
        self.paused = False

    # -- actuators ------------------------------------------------------------------------

    def set_wheel_speeds(self, right_rad_s: float, left_rad_s: float) -> None:
        """Velocity set-points of the wheel servos, rad/s, clamped to their limits."""
        self._command(self._robot.wheels, (right_rad_s, left_rad_s))

    def set_joint_speeds(self, speeds_rad_s: Sequence[float]) -> None:
        """Velocity set-points of the six joint servos j1 … j6, rad/s, clamped to their limits."""
        if len(speeds_rad_s) != len(ARM_JOINTS):
            raise ValueError(f"expected {len(ARM_JOINTS)} joint speeds, got {len(speeds_rad_s)}")
        self._command(self._robot.arm, speeds_rad_s)

    # -- sensors --------------------------------------------------------------------------

    def read_wheel_angles(self) -> WheelAngles:
        """Wheel encoders (right, left), rad, with the odometry errors; stamped ``time_s``."""
        right, left = self._wheel_odometry.reading_rad().tolist()
        return WheelAngles(right, left, self.time_s)

    def read_joint_angles(self) -> JointAngles:
        """Arm encoders j1 … j6, rad (quantized to their resolution); stamped ``time_s``."""
        angles = quantized(self.true_joint_angles_rad(), self.params.arm_encoders.resolution_rad)
        return JointAngles(tuple(angles.tolist()), self.time_s)

    def read_wrench(self) -> WrenchSample:
        """The latest raw F/T sample (sensor frame, tool weight included, bias and noise)."""
        return self._ft_sample

    # -- ground truth (evaluation only) ---------------------------------------------------

    def true_base_pose(self) -> np.ndarray:
        """[x m, y m, yaw rad] of ``base_link`` in the world (not the COM pose PyBullet gives)."""
        position, orientation = self._base_link_pose()
        yaw = self._client.getEulerFromQuaternion(orientation)[2]
        return np.array([position[0], position[1], yaw])

    def true_pen_tip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and orientation (quaternion x, y, z, w) of ``pen_tip`` in the world."""
        state = self._client.getLinkState(self._robot.body, self._robot.pen_tip,
                                          computeForwardKinematics=True)
        return np.array(state[4]), np.array(state[5])

    def true_contact_force_n(self) -> float:
        """Total normal force between the robot and the board at the last step, N."""
        contacts = self._client.getContactPoints(self._robot.body, self._board_body)
        return float(sum(contact[9] for contact in contacts))

    def true_contact_force_vector_n(self) -> np.ndarray:
        """Force the robot exerts on the board at the last step, world frame, N: the contacts'
        normal forces along the board's inward normal, plus their friction forces."""
        force = np.zeros(3)
        for contact in self._client.getContactPoints(self._robot.body, self._board_body):
            normal_on_board, normal_n = np.array(contact[7]), contact[9]
            friction = contact[10] * np.array(contact[11]) + contact[12] * np.array(contact[13])
            force -= normal_n * normal_on_board + friction
        return force

    def true_wheel_angles_rad(self) -> np.ndarray:
        """[right, left] wheel joint angles, rad, as PyBullet has them."""
        return self._joint_angles(self._robot.wheels)

    def true_joint_angles_rad(self) -> np.ndarray:
        """[j1 … j6] joint angles, rad, as PyBullet has them."""
        return self._joint_angles(self._robot.arm)

    def true_wrench(self) -> np.ndarray:
        """The noiseless, unbiased wrench of the tool on the F/T sensor, sensor frame, now."""
        reaction = self._client.getJointState(self._robot.body, self._robot.ft_joint)[2]
        return self._reaction_to_sensor_load @ np.asarray(reaction)

    def tool_mass_kg(self) -> float:
        """Mass past the F/T sensor (the ``ft_sensor`` body and the pen), kg."""
        return sum(self._client.getDynamicsInfo(self._robot.body, link)[0]
                   for link in (self._robot.ft_joint, self._robot.pen_tip))

    def set_configuration(self, base_pose: Sequence[float], arm_q_rad: Sequence[float]) -> None:
        """Teleport the robot to (x, y, yaw) and joint angles, at rest (for kinematic tests)."""
        self._place_base(base_pose)
        for servo, angle in zip(self._robot.arm, arm_q_rad):
            self._client.resetJointState(self._robot.body, servo.index, angle, 0.0)

    # -- internals ------------------------------------------------------------------------

    def _build_world(self, base_pose: Sequence[float], arm_q_rad: Sequence[float]) -> None:
        client, params = self._client, self.params
        client.setGravity(0.0, 0.0, -GRAVITY_M_S2)
        client.setPhysicsEngineParameter(fixedTimeStep=params.physics_dt_s,
                                         numSolverIterations=params.solver_iterations,
                                         deterministicOverlappingPairs=1)
        ground = client.createMultiBody(0.0, client.createCollisionShape(pybullet.GEOM_PLANE))
        client.changeDynamics(ground, -1, lateralFriction=1.0)
        self._robot = self._load_robot(base_pose)
        self._reaction_to_sensor_load = self._sensor_load_transform(self._robot.body,
                                                                    self._robot.ft_joint)
        self._board_body = create_board(client, self.board)
        self.set_configuration(base_pose, arm_q_rad)
        self._command(self._robot.wheels, (0.0, 0.0))
        self._command(self._robot.arm, (0.0,) * len(ARM_JOINTS))
        for _ in range(params.settle_steps):
            client.stepSimulation()
        self.physics_steps = 0
        rng = np.random.default_rng(params.seed)
        self._wheel_odometry = WheelOdometrySensor(params.wheel_encoders, params.odometry_errors,
                                                   rng, self.true_wheel_angles_rad())
        self._force_sensor = ForceTorqueSensor(params.force_sensor, rng)
        self._ft_sample = self._force_sensor.sample(self.true_wrench(), 0.0)

    def _load_robot(self, base_pose: Sequence[float]) -> _RobotIndex:
        client = self._client
        x, y, yaw = base_pose
        body = client.loadURDF(str(self.params.urdf_path), basePosition=[x, y, WHEEL_RADIUS_M],
                               baseOrientation=client.getQuaternionFromEuler([0.0, 0.0, yaw]),
                               flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER)
        robot = _RobotIndex(body)
        joints = {client.getJointInfo(body, i)[1].decode(): client.getJointInfo(body, i)
                  for i in range(client.getNumJoints(body))}
        links = {info[12].decode(): info[0] for info in joints.values()}
        robot.wheels = [_Servo(joints[n][0], joints[n][11], joints[n][10]) for n in WHEEL_JOINTS]
        robot.arm = [_Servo(joints[n][0], joints[n][11], joints[n][10]) for n in ARM_JOINTS]
        robot.ft_joint = joints[FT_SENSOR_JOINT][0]
        robot.pen_tip = links[PEN_TIP_LINK]
        robot.casters = [links[name] for name in CASTER_LINKS]
        for servo in robot.wheels:
            client.changeDynamics(body, servo.index, lateralFriction=self.params.wheel_friction)
        for caster in robot.casters:
            client.changeDynamics(body, caster, lateralFriction=0.0)
        client.changeDynamics(body, robot.pen_tip, lateralFriction=1.0)
        client.enableJointForceTorqueSensor(body, robot.ft_joint, True)
        return robot

    def _sensor_load_transform(self, body: int, ft_link: int) -> np.ndarray:
        """6x6: PyBullet's reaction on the sensor joint → the tool's load in the sensor frame.

        PyBullet reports the wrench that the parent exerts on the child link, in the child's
        inertial (COM) frame, moment about the COM. The load is its opposite; it is moved to
        the link frame, then to the sensor's measurement frame.
        """
        client, sensor = self._client, self.params.force_sensor
        com_position, com_orientation = client.getDynamicsInfo(body, ft_link)[3:5]
        com_rotation = _rotation(client, com_orientation)
        link_in_com = wrench_transform(com_rotation.T, -com_rotation.T @ com_position)
        sensor_rotation = _rotation(client, client.getQuaternionFromEuler(sensor.frame_rpy_rad))
        sensor_in_link = wrench_transform(sensor_rotation, np.asarray(sensor.frame_xyz_m))
        return -sensor_in_link @ link_in_com

    def _place_base(self, base_pose: Sequence[float]) -> None:
        """Put ``base_link`` at (x, y, yaw) on the ground, at rest (PyBullet places the COM)."""
        client, body = self._client, self._robot.body
        x, y, yaw = base_pose
        link_orientation = client.getQuaternionFromEuler([0.0, 0.0, yaw])
        com_position, com_orientation = client.getDynamicsInfo(body, -1)[3:5]
        position, orientation = client.multiplyTransforms([x, y, WHEEL_RADIUS_M], link_orientation,
                                                          com_position, com_orientation)
        client.resetBasePositionAndOrientation(body, position, orientation)
        client.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def _base_link_pose(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        client, body = self._client, self._robot.body
        com_position, com_orientation = client.getBasePositionAndOrientation(body)
        local_position, local_orientation = client.getDynamicsInfo(body, -1)[3:5]
        inverse = client.invertTransform(local_position, local_orientation)
        return client.multiplyTransforms(com_position, com_orientation, *inverse)

    def _command(self, servos: list[_Servo], speeds_rad_s: Sequence[float]) -> None:
        clamped = [min(max(float(speed), -s.max_speed_rad_s), s.max_speed_rad_s)
                   for s, speed in zip(servos, speeds_rad_s)]
        self._client.setJointMotorControlArray(
            self._robot.body, [s.index for s in servos], pybullet.VELOCITY_CONTROL,
            targetVelocities=clamped, forces=[s.max_effort_nm for s in servos])

    def _joint_angles(self, servos: list[_Servo]) -> np.ndarray:
        states = self._client.getJointStates(self._robot.body, [s.index for s in servos])
        return np.array([state[0] for state in states])

    def _sense(self) -> None:
        """After each physics step: count wheel rotation; take the F/T sample when due."""
        self._wheel_odometry.update(self.true_wheel_angles_rad())
        if self.physics_steps % self._ft_period_steps == 0:
            self._ft_sample = self._force_sensor.sample(self.true_wrench(), self.time_s)


def _rotation(client: BulletClient, quaternion: Sequence[float]) -> np.ndarray:
    return np.array(client.getMatrixFromQuaternion(quaternion)).reshape(3, 3)

