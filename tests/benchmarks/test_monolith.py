"""The monolith of benchmarks/monolith.py against the deployment it stands for: the nominal
mission's components, each in its own process in lockstep (a real clock master, real Zenoh
sessions), and the same components in one loop with in-memory ports, GoAndWrite queued before
tick 0 in both. Every sample of every port must be the same, byte for byte, tick for tick: the
monolith keeps lockstep's semantics (a reader sees its writer as of the end of the last tick)."""

from __future__ import annotations

from genomz.deploy import load
from genomz.deploy.resolve import resolve
from genomz.process import ComponentPlan
from genomz.transport import pack_sample
from tests.h2bis_support import PortLog, deployment, wait_for

from benchmarks.monolith import DEPLOYMENT, Monolith, in_ports_by_source, mission_ended, sample_path_cpu_s
from h2bis.ports import ODOMETRY, WHEEL_CMD

TICKS = 300
"""1.5 s of the mission: its start, the plan, the first move under way (platform and arm)."""
PORTS = ["twin/truth", "twin/wheel_encoders", "twin/arm_encoders", "twin/ft_raw", "locomotion/wheel_cmd",
         "locomotion/odometry", "arm/joint_cmd", "arm/joint_state", "force/wrench", "supervisor/speed_cmd",
         "supervisor/joint_speed_cmd", "supervisor/telemetry", "supervisor/mission_state"]


def monolith_samples(ticks: int) -> dict[str, list[bytes]]:
    """The monolith's port samples over ``ticks`` ticks of the mission, packed as ports send them."""
    monolith = Monolith(resolve(load(DEPLOYMENT)), lambda _: None)
    try:
        monolith.queue_mission()
        for _ in range(ticks):
            monolith.tick()
        return {p: [pack_sample(s.timestamp, s.seq, s.value) for s in monolith.samples(*p.split("/"))]
                for p in PORTS}
    finally:
        monolith.close()


def test_monolith_matches_the_lockstep_deployment_sample_for_sample(tmp_path):
    d = resolve(load(DEPLOYMENT))
    hosted = {name: ComponentPlan(c.spec, params=c.params, connections=c.connections, drivers=c.drivers)
              for name, c in d.components.items()}
    expected = monolith_samples(TICKS)
    assert expected["supervisor/speed_cmd"], "the mission commanded nothing: the test would prove nothing"
    with deployment(tmp_path, "monolith", hosted) as deployed:
        log = PortLog(deployed.client, PORTS)
        try:
            comp, _, service = d.mission.call.partition(".")
            deployed[comp].call(service, wait=False, **d.mission.args)
            deployed.run_ticks(TICKS, timeout_s=120.0)
            wait_for(lambda: all(len(log.raw[p]) >= len(expected[p]) for p in PORTS), timeout_s=30.0)
            got = {p: list(log.raw[p]) for p in PORTS}
        finally:
            log.close()
    for port in PORTS:
        assert len(got[port]) == len(expected[port]), f"{port}: {len(got[port])} samples deployed, {len(expected[port])} in the monolith"
        first = next((i for i, (a, b) in enumerate(zip(got[port], expected[port])) if a != b), None)
        assert first is None, f"{port}: sample {first} differs"


LAUNCHER_OUTPUT = """deployment blackboard.toml: namespace h2bis, clock lockstep at 200 Hz, peers on loopback
mission: supervisor.GoAndWrite(message='LAAS', board=[2.0, 0.0, 0.0], letter_height_m=0.05)
      0.54 s simulated,   1.7 s wall: mode MOVE, stroke 0
"""


def test_the_thread_figures_end_with_the_line_that_gives_the_missions_outcome():
    assert not mission_ended(LAUNCHER_OUTPUT), "the call alone: the mission runs"
    assert mission_ended(LAUNCHER_OUTPUT + "mission: normal_stop after 73.6 s simulated (78.9 s wall), 8 strokes written\n")
    assert mission_ended(LAUNCHER_OUTPUT + "mission: done in 3.2 s\n")
    assert mission_ended(LAUNCHER_OUTPUT + "mission failed after 2.0 s: supervisor::no_data {port: odometry}\n")
    assert mission_ended("mission failed: NoAnswer: supervisor is not running\n"), "failed before its call was said"


def test_each_out_port_is_read_by_the_in_ports_the_deployment_connects_to_it():
    readers = in_ports_by_source(resolve(load(DEPLOYMENT)))
    assert readers["locomotion/wheel_cmd"] == [("twin", WHEEL_CMD)]
    assert sorted(name for name, _ in readers["locomotion/odometry"]) == ["force", "supervisor"]
    assert all(t is ODOMETRY for _, t in readers["locomotion/odometry"])
    assert "twin/truth" not in readers, "ground truth is for the evaluation: no component reads it"


def test_the_port_samples_of_a_deployed_run_cost_each_process_that_writes_or_reads_them(nominal_mission):
    assert nominal_mission.returncode == 0, nominal_mission.output[-500:]
    cost_s = sample_path_cpu_s(nominal_mission.run_dir / "session.mcap")
    assert set(cost_s) == {"twin", "locomotion", "arm", "force", "supervisor"}
    assert all(spent_s > 0 for spent_s in cost_s.values()), cost_s
