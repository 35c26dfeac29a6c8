"""genomz foxglove on the running H2bis components deployment (deploy/components.toml, lockstep,
the real PyBullet twin), through a real Foxglove WebSocket client: a channel per port of every
component, simulated time on every message, the run folder's logs, and the robot driven from
a Foxglove service call while /tf and the twin's truth follow."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import pytest

import genomz
from genomz.procs import stop_processes
from genomz.transport import clock_key, unpack_sample
from tests.genomz.foxglove.foxglove_client import VIEW, FoxgloveClient, frames, log_entry, start_server, stop_server
from tests.support import ROOT, unique_ns

COMPONENTS = ["twin", "locomotion", "arm", "force", "supervisor"]
WALL_NS_2020 = 1_577_836_800 * 10**9
"""Any wall time now is past this; simulated time since the twin started is far below it."""


@contextmanager
def components_deployment(run_dir: Path, ns: str) -> Iterator[None]:
    """``genomz launch deploy/components.toml`` (no mission: it runs until SIGINT), once running."""
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", "deploy/components.toml",
                             "--run-dir", str(run_dir), "--set", f"namespace={ns}"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("running"):
                break
        else:
            raise AssertionError(f"the deployment did not come up: {''.join(lines)}")
        threading.Thread(target=proc.stdout.read, daemon=True).start()  # keep its pipe drained
        yield
    finally:
        stop_processes([proc], [(signal.SIGINT, 40.0), (signal.SIGKILL, 0.0)])


class ClockWatch:
    """The latest ``<ns>/@clock`` time seen, in ns."""

    def __init__(self, client: genomz.Client):
        self.t_ns: int | None = None
        self._sub = client.session.declare_subscriber(clock_key(client.ns), self._on_tick)

    def _on_tick(self, sample) -> None:
        self.t_ns = round(unpack_sample(sample.payload.to_bytes())[0] * 1e9)

    def close(self) -> None:
        self._sub.undeclare()


@contextmanager
def lockstep_served(tmp_path: Path, prefix: str, *view: str) -> Iterator[tuple[genomz.Client, FoxgloveClient, ClockWatch, dict]]:
    """The server first (``view``: its options giving the view), watching the run folder, a
    client subscribed to /log and /robot_description (subscription ids by topic), then the
    deployment, as the launcher does it."""
    ns = unique_ns(prefix)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    server = start_server(ns, *view, "--log-dir", str(run_dir))
    try:
        with FoxgloveClient.open(server.url) as fox, genomz.connect(ns=ns) as client:
            early = {topic: fox.subscribe(topic) for topic in ("/log", "/robot_description")}
            clock = ClockWatch(client)
            try:
                with components_deployment(run_dir, ns):
                    yield client, fox, clock, early
            finally:
                clock.close()
    finally:
        code, err = stop_server(server.proc)
        assert code == 0, err


def test_every_port_of_every_component_is_a_channel_and_every_time_is_simulated(tmp_path):
    with lockstep_served(tmp_path, "fox_lockstep", "--view", VIEW) as (client, fox, clock, early):
        expected = {f"/{c}/{p['name']}" for c in COMPONENTS
                    for p in client.interface(c).raw["ports"] if p["direction"] == "out"}
        assert "/twin/truth" in expected and "/supervisor/genom_state" in expected
        fox.until(lambda: expected <= {ch["topic"] for ch in fox.channels.values()}, 30)
        truth, tf = fox.subscribe("/twin/truth"), fox.subscribe("/tf")
        fox.until(lambda: len(fox.received(truth)) >= 20 and len(fox.received(tf)) >= 20, 30)
        clock_ns = clock.t_ns
        for sub in (truth, tf):
            times = [m.log_time_ns for m in fox.received(sub)]
            assert times == sorted(times)
            assert times[-1] < WALL_NS_2020 < time.time_ns()  # simulated time, not the wall's
            assert abs(times[-1] - clock_ns) < 2e9  # close to the clock's (read a bit later)
        stamps = [(t, m["stamp_s"]) for t, m in fox.json_messages(truth)]
        assert all(abs(t - stamp_s * 1e9) < 10e6 for t, stamp_s in stamps)  # the sample's own time
        fox.until(lambda: fox.times_ns and 0 < fox.times_ns[-1] < WALL_NS_2020)  # the server's time too
        log, urdf = early["/log"], early["/robot_description"]
        fox.until(lambda: {log_entry(m.payload) for m in fox.received(log)} >= {
            ("twin", "[twin] twin up (lockstep)"), ("arm", "[arm] arm up (lockstep)")}, 30)  # named after their files
        sent = [m.log_time_ns for m in fox.received(urdf)]
        assert sent[0] > WALL_NS_2020 > sent[-1]  # at wall time before the first tick, again at the clock's after it



def test_the_h2bis_view_shows_the_robot_and_a_drive_called_from_foxglove_moves_its_base_in_tf(tmp_path):
    with lockstep_served(tmp_path, "fox_drive", "--deployment", "deploy/components.toml") as (client, fox, clock, early):
        truth, tf, scene = (fox.subscribe(t) for t in ("/twin/truth", "/tf", "/scene"))
        urdf = early["/robot_description"]
        assert "<robot" in fox.until(lambda: fox.json_messages(urdf), 30)[0][1]["data"]
        assert b"board" in fox.until(lambda: fox.received(scene))[0].payload
        fox.until(lambda: fox.json_messages(truth))
        x0 = fox.json_messages(truth)[-1][1]["base"][0]
        reply = fox.call("/locomotion/Drive", {"v_mps": 0.2, "duration_s": 1.0}, timeout_s=60)
        assert reply["output"]["x_m"] > 0.1, reply
        fox.until(lambda: fox.json_messages(truth)[-1][1]["base"][0] > x0 + 0.1, 20)
        moved = [frames(m.payload) for m in fox.received(tf)]
        assert {"link1", "link6", "pen_tip"} <= set().union(*moved)  # the arm's joints too
        bases = [f["base_link"] for f in moved if "base_link" in f]
        assert len(bases) > 50  # 50 Hz of simulated time, over more than a second of it
        assert bases[-1] > bases[0] + 0.1
        assert bases[-1] == pytest.approx(fox.json_messages(truth)[-1][1]["base"][0], abs=0.01)
