"""The force component against the real twin (with the arm and locomotion components), in
lockstep, each in its own process."""

import numpy as np
import pytest

import genomz
from codels.control.model import NOMINAL_WRITING_Q_ARM
from genomz.process import ComponentPlan
from sim.sensors import ForceSensorParams
from tests.h2bis_support import ARM, FORCE, LOCOMOTION, TWIN, deployment

STIFFNESS_N_PER_M = 1e4
DEPTH_M = 5.0 / STIFFNESS_N_PER_M  # the 5 N set-point of DESIGN §5


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    world = {"seed": 5, "initial_arm_q_rad": NOMINAL_WRITING_Q_ARM.tolist()}
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": world}), "arm": ComponentPlan(ARM),
              "locomotion": ComponentPlan(LOCOMOTION), "force": ComponentPlan(FORCE)}
    with deployment(tmp_path_factory.mktemp("force"), "force", hosted) as d:
        d.run_ticks(40)
        yield d


def mean_wrench(d, ticks: int) -> np.ndarray:
    """The mean of the wrench port over ``ticks`` ticks (one sample every other tick)."""
    reader = d.client.component("force").port("wrench")
    samples = []
    for _ in range(ticks // 2):
        d.run_ticks(2)
        value = reader.read().value
        samples.append(value["force_n"] + value["torque_nm"])
    return np.mean(samples, axis=0)


def test_after_calibrate_the_pen_at_rest_reads_zero(robot):
    d = robot
    rq = d["force"].Calibrate(duration_s=0.5, wait=False)
    d.run_ticks(110)
    out = rq.wait(timeout=5)
    assert out["samples"] == 50
    true_bias = ForceSensorParams().force_bias_n
    np.testing.assert_allclose(out["bias_force_n"], true_bias, atol=0.03)  # noise 0.05 N / sqrt(50)
    wrench = mean_wrench(d, 40)
    print(f"at rest after Calibrate: force {np.round(wrench[:3], 3)} N, torque {np.round(wrench[3:], 4)} N·m")
    assert np.abs(wrench[:3]).max() < 0.05 and np.abs(wrench[3:]).max() < 0.01


def test_pressing_the_board_reads_stiffness_times_depth_along_the_normal(robot):
    d = robot
    pen = d.client.component("twin").port("truth").read().value["pen_position"]
    d["twin"].PlaceBoard(x_m=pen[0] - DEPTH_M, y_m=pen[1], z_m=pen[2], stiffness_n_per_m=STIFFNESS_N_PER_M)
    d.run_ticks(100)
    wrench = mean_wrench(d, 40)
    truth = np.array(d.client.component("twin").port("truth").read().value["contact_force_n"])
    print(f"pen pressed {DEPTH_M * 1e3:.1f} mm into a {STIFFNESS_N_PER_M:.0f} N/m board: force "
          f"{np.round(wrench[:3], 3)} N, truth {np.round(truth, 3)} N, ke*depth = {STIFFNESS_N_PER_M * DEPTH_M} N")
    assert wrench[0] == pytest.approx(STIFFNESS_N_PER_M * DEPTH_M, rel=0.10)  # along the inward normal, +x
    assert wrench[0] == pytest.approx(truth[0], abs=0.2)
    # along the surface: friction holding the pen where the board appeared (coefficient 0.3)
    assert np.hypot(wrench[1], wrench[2]) < 0.3 * wrench[0] + 0.1
    d["twin"].PlaceBoard()
    d.run_ticks(40)
    assert np.abs(mean_wrench(d, 20)[:3]).max() < 0.1


def test_filter_and_bias_services(robot):
    d = robot
    with pytest.raises(genomz.BadInput):
        d["force"].SetFilter(cutoff_hz=80.0)  # above Nyquist at 100 Hz
    assert d["force"].GetFilter() == {"cutoff_hz": 15.0}
    d["force"].SetFilter(cutoff_hz=5.0)
    assert d["force"].GetFilter() == {"cutoff_hz": 5.0}
    bias = d["force"].GetBias()
    d["force"].SetBias(bias_force_n=[bias["bias_force_n"][0] - 1.0, *bias["bias_force_n"][1:]],
                       bias_torque_nm=bias["bias_torque_nm"])
    d.run_ticks(200)  # 2 s: the 5 Hz filter has settled
    # in the writing pose the sensor's x axis is the world's -z: a bias 1 N lower on x makes the
    # sensor's contact load 1 N higher along its x, which is the pen pushing 1 N along world +z
    assert mean_wrench(d, 20)[2] == pytest.approx(1.0, abs=0.05)
    d["force"].SetBias(**bias)
    d["force"].SetFilter(cutoff_hz=15.0)
