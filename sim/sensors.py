"""The twin's sensor models: each a frozen parameter set and a model fed with ground truth.

They know nothing of PyBullet: the twin hands them true values (wheel and joint angles, the
wrench the tool exerts on the sensor) and they return what the real sensor would report. Every
random draw comes from the numpy ``Generator`` the twin gives them, seeded from
``TwinParams.seed``, so that two runs with the same seed report the same values, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from h2bis.drivers.force_sensor import WrenchSample

WHEEL_COUNT = 2
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class WheelEncoderParams:
    """Incremental encoders on the wheels: counts per wheel revolution (after the gearbox)."""

    ticks_per_turn: int = 20_000

    @property
    def resolution_rad(self) -> float:
        return TWO_PI / self.ticks_per_turn


@dataclass(frozen=True)
class OdometryErrorParams:
    """What makes odometry drift, expressed on the wheel angles that odometry integrates.

    - ``wheel_radius_error_std``: each wheel's true radius is ``r * (1 + e)``, ``e`` drawn once
      per wheel from N(0, std) (relative). The twin's physics keeps the nominal radius; the
      error is applied as the equivalent scale on the angle reported, so that odometry with
      the nominal radius errs exactly as it would with the wrong one.
    - ``slip_noise_rad_per_sqrt_rad``: wheel/ground slip as a random walk in the counted angle,
      whose standard deviation grows as the square root of the wheel's rotation (rad).
    """

    wheel_radius_error_std: float = 0.002
    slip_noise_rad_per_sqrt_rad: float = 0.001


@dataclass(frozen=True)
class ArmEncoderParams:
    """Absolute encoders on the arm joints: one resolution (rad per count) for all six."""

    resolution_rad: float = TWO_PI / 2**16


@dataclass(frozen=True)
class ForceSensorParams:
    """The wrist 6-axis F/T sensor.

    Noise is white and Gaussian, per axis; the bias is constant. The sensor's measurement
    frame is given relative to the ``ft_sensor`` link frame of the URDF (translation, m, and
    roll-pitch-yaw, rad, as in URDF ``<origin>``).
    """

    sample_rate_hz: float = 100.0
    force_noise_std_n: float = 0.05
    torque_noise_std_nm: float = 0.003
    force_bias_n: tuple[float, float, float] = (0.20, -0.15, 0.30)
    torque_bias_nm: tuple[float, float, float] = (0.005, -0.004, 0.002)
    frame_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frame_rpy_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)


def quantized(angles_rad: np.ndarray, resolution_rad: float) -> np.ndarray:
    """``angles_rad`` as an encoder of that resolution reports them (nearest count)."""
    return np.round(np.asarray(angles_rad) / resolution_rad) * resolution_rad


class WheelOdometrySensor:
    """The two wheel encoders (right, left), with the odometry error sources folded in."""

    def __init__(self, encoder: WheelEncoderParams, errors: OdometryErrorParams,
                 rng: np.random.Generator, true_angles_rad: np.ndarray) -> None:
        self.encoder = encoder
        self.errors = errors
        self.radius_scale = 1.0 + rng.normal(0.0, errors.wheel_radius_error_std, WHEEL_COUNT)
        self._rng = rng
        self._last_true_rad = np.array(true_angles_rad, dtype=float)
        self._counted_rad = np.array(true_angles_rad, dtype=float)

    def update(self, true_angles_rad: np.ndarray) -> None:
        """Count the wheels' rotation since the last update (call once per physics step)."""
        rotation_rad = true_angles_rad - self._last_true_rad
        slip_rad = (self.errors.slip_noise_rad_per_sqrt_rad * np.sqrt(np.abs(rotation_rad))
                    * self._rng.standard_normal(WHEEL_COUNT))
        self._counted_rad += rotation_rad * self.radius_scale + slip_rad
        self._last_true_rad = np.array(true_angles_rad, dtype=float)

    def reading_rad(self) -> np.ndarray:
        """The encoder angles (right, left), rad, at the last update."""
        return quantized(self._counted_rad, self.encoder.resolution_rad)


class ForceTorqueSensor:
    """Adds the sensor's bias and noise to the true wrench in its measurement frame."""

    def __init__(self, params: ForceSensorParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._bias = np.concatenate([params.force_bias_n, params.torque_bias_nm])
        self._noise_std = np.repeat([params.force_noise_std_n, params.torque_noise_std_nm], 3)

    def sample(self, true_wrench: np.ndarray, stamp_s: float) -> WrenchSample:
        """One raw sample of ``true_wrench`` = [fx fy fz N, tx ty tz N·m], sensor frame."""
        raw = true_wrench + self._bias + self._noise_std * self._rng.standard_normal(6)
        return WrenchSample(tuple(raw[:3].tolist()), tuple(raw[3:].tolist()), stamp_s)


def wrench_transform(rotation: np.ndarray, origin_m: np.ndarray) -> np.ndarray:
    """The 6x6 matrix that re-expresses a wrench given in frame A in frame B.

    ``rotation`` (3x3) and ``origin_m`` (3,) are frame B's orientation and origin in frame A. A
    wrench [f; t] with the moment about A's origin becomes [R^T f; R^T (t - p x f)], the moment
    about B's origin.
    """
    p = np.asarray(origin_m, dtype=float)
    p_cross = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    rt = np.asarray(rotation, dtype=float).T
    transform = np.zeros((6, 6))
    transform[:3, :3] = rt
    transform[3:, :3] = -rt @ p_cross
    transform[3:, 3:] = rt
    return transform
