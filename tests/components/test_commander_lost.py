"""Locomotion and arm halt as soon as the process writing their commands dies: its liveliness
token goes (the kernel closes its sockets), long before the 50 ms watchdog would notice. The
watchdogs are set to 10 s here, so that only the liveliness can stop the robot."""

import os
import signal

import numpy as np

from genomz.process import ComponentPlan
from tests.h2bis_support import ARM, LOCOMOTION, TICK_S, TWIN, PortLog, deployment, wait_for

PILOT = "tests/fixtures/components/pilot.py"
WATCHDOG_S = 10.0


def test_killing_the_commander_halts_wheels_and_joints_before_the_watchdog(tmp_path):
    hosted = {"twin": ComponentPlan(TWIN, drivers={"world": {"seed": 3}}),
              "locomotion": ComponentPlan(LOCOMOTION, params={"watchdog_s": WATCHDOG_S},
                                          connections={"speed_cmd": "pilot/speed_cmd"}),
              "arm": ComponentPlan(ARM, params={"watchdog_s": WATCHDOG_S},
                                   connections={"joint_speed_cmd": "pilot/joint_speed_cmd"}),
              "pilot": ComponentPlan(PILOT)}
    with deployment(tmp_path, "commander_lost", hosted) as d:
        log = PortLog(d.client, ["locomotion/wheel_cmd", "arm/joint_cmd"])
        try:
            d["pilot"].Command(v_mps=0.2, omega_radps=0.0, dq_radps=[0.1, 0, 0, 0, 0, 0], sending=True)
            d.run_ticks(100)
            wheels = lambda: max(abs(v["right_rad_s"]) for _, _, v in log.samples("locomotion/wheel_cmd")[-2:])
            joint1 = lambda: max(abs(v["speeds_rad_s"][0]) for _, _, v in log.samples("arm/joint_cmd")[-2:])
            assert wheels() > 1.0 and joint1() > 0.05  # 0.2 m/s on 0.1 m wheels; 0.1 rad/s
            os.kill(d.procs["pilot"].pid, signal.SIGKILL)
            d.procs["pilot"].wait(5)
            # the master drops the pilot once its token is gone; then each tick is 5 ms of sim time
            assert wait_for(lambda: "pilot" not in d.master.participants, 10.0)
            d.run_ticks(20)
            print(f"commander killed: wheel command {wheels():.4f} rad/s, joint 1 {joint1():.4f} rad/s "
                  f"{20 * TICK_S * 1e3:.0f} ms of sim time later (watchdogs at {WATCHDOG_S:.0f} s)")
            assert wheels() < 1e-6 and joint1() < 0.01  # the arm's hold loop keeps a small correction
            assert np.isfinite(d.client.component("locomotion").port("odometry").read().value["x_m"])
        finally:
            log.close()
