"""genomz foxglove against hosted components in realtime, through a real Foxglove WebSocket
client: server info, channels per port with their schemas, messages, services, the view's
channels, the URDF and its assets, the run folder's logs, components leaving, hostile bytes."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import time
from contextlib import contextmanager
from typing import Iterator

import msgpack
import pytest

import genomz
from genomz.foxglove.ports import port_schema
from genomz.procs import stop_processes
from genomz.transport import alive_key, interface_key, pack_sample, port_key
from tests.genomz.foxglove.foxglove_client import (
    VIEW, FoxgloveClient, Served, frames, log_entry, server_command, server_env, start_server, stop_server,
)
from tests.support import DEMO, ROOT, hosted, start_host, stop_host, unique_ns, wait_for

FIXTURE_MESH_URI = "package://fixture/meshes/base.stl"


@contextmanager
def served(ns: str, *options: str) -> Iterator[Served]:
    server = start_server(ns, *options)
    try:
        yield server
    finally:
        if server.proc.poll() is None:
            stop_server(server.proc)


@contextmanager
def demo_served(prefix: str, *options: str) -> Iterator[tuple[genomz.ComponentProxy, Served, FoxgloveClient]]:
    ns = unique_ns(prefix)
    with hosted(DEMO, "demo", ns) as (_, demo, _proc), served(ns, *options) as server, \
            FoxgloveClient.open(server.url) as fox:
        yield demo, server, fox


def test_server_info_and_one_json_channel_per_out_port_with_its_schema():
    with demo_served("fox_info") as (demo, server, fox):
        fox.until(lambda: fox.server_info and fox.channel("/demo/Mobile") and fox.channel("/demo/genom_state"))
        assert {"services", "time"} <= set(fox.server_info["capabilities"])
        ports = {p["name"]: p for p in demo.interface.raw["ports"] if p["direction"] == "out"}
        served_topics = {c["topic"] for c in fox.channels.values()}
        assert served_topics == {f"/demo/{name}" for name in ports} | {"/log"}  # no view: ports, warnings
        for name, port in ports.items():
            channel = fox.channel(f"/demo/{name}")
            assert (channel["encoding"], channel["schemaEncoding"]) == ("json", "jsonschema")
            assert json.loads(channel["schema"]) == port_schema(port["schema"], f"demo/{name}", port["doc"])


def test_a_subscribed_port_streams_its_samples_as_json_at_their_wall_time_of_receipt():
    with demo_served("fox_stream") as (demo, server, fox):
        sub = fox.subscribe("/demo/Mobile")
        before_ns = time.time_ns()
        demo.MoveDistance(distance=0.05, wait=False)
        messages = fox.until(lambda: len(fox.json_messages(sub)) >= 10 and fox.json_messages(sub))
        positions = [m["position"] for _, m in messages]
        assert positions == sorted(positions) and positions[-1] > positions[0]
        assert all(set(m) == {"position", "speed"} for _, m in messages)
        times = [t for t, _ in messages]
        assert times == sorted(times)
        assert abs(times[-1] - before_ns) < 30e9  # realtime: wall time, in ns since the epoch
        fox.until(lambda: fox.times_ns and fox.times_ns[-1] > before_ns)  # the server's time: the wall's too


def test_zenoh_is_subscribed_for_a_port_only_while_a_foxglove_client_subscribes_to_it():
    ns = unique_ns("fox_lazy")
    with hosted(DEMO, "demo", ns) as (client, _, _proc), served(ns) as server, FoxgloveClient.open(server.url) as fox:
        fox.until(lambda: fox.channel("/demo/genom_state"))
        probe = client.session.declare_publisher(port_key(ns, "demo", "genom_state"))
        try:
            time.sleep(1.0)
            assert not probe.matching_status.matching  # advertised, but nobody watches: no zenoh subscriber
            sub = fox.subscribe("/demo/genom_state")
            assert wait_for(lambda: probe.matching_status.matching, 10)
            fox.until(lambda: fox.received(sub))
            fox.unsubscribe(sub)
            assert wait_for(lambda: not probe.matching_status.matching, 10)
        finally:
            probe.undeclare()


def test_services_are_callable_from_foxglove_an_activity_answering_when_it_ends():
    with demo_served("fox_services") as (demo, server, fox):
        names = fox.until(lambda: {s["name"] for s in fox.services.values()} >= {"/demo/MoveDistance", "/demo/GetSpeed"}
                          and {s["name"] for s in fox.services.values()})
        assert {f"/demo/{s['name']}" for s in demo.interface.raw["services"]} - {"/demo/kill", "/demo/connect_port"} == names
        started = time.monotonic()
        assert fox.call("/demo/MoveDistance", {"distance": 0.05}) == {"output": {"position": pytest.approx(0.05)}}
        assert time.monotonic() - started > 0.3  # 5 cm at 0.1 m/s: it waited for the end
        assert demo.port("Mobile").read().value["position"] == pytest.approx(0.05)
        assert fox.call("/demo/SetSpeed", {"speed": 0.2}) == {"output": None}
        assert fox.call("/demo/GetSpeed", {}) == {"output": {"speed": 0.2}}
        refused = fox.call("/demo/SetSpeed", {"speed": 5.0})["failure"]
        assert "demo::bad_speed" in refused and "\n" not in refused
        assert "sped" in fox.call("/demo/SetSpeed", {"sped": 0.1})["failure"]
        request = {s["name"]: s for s in fox.services.values()}["/demo/SetSpeed"]["request"]
        assert json.loads(request["schema"])["properties"]["speed"]["type"] == "number"


def test_the_view_gives_the_urdf_its_assets_the_scene_and_transforms_while_the_robot_moves():
    with demo_served("fox_view", "--view", VIEW) as (demo, server, fox):
        fox.until(lambda: all(fox.channel(t) for t in ("/tf", "/scene", "/log", "/robot_description")))
        schemas = {c["topic"]: c["schemaName"] for c in fox.channels.values()}
        assert (schemas["/tf"], schemas["/scene"], schemas["/log"]) == \
               ("foxglove.FrameTransforms", "foxglove.SceneUpdate", "foxglove.Log")
        urdf_sub, scene_sub, tf_sub, log_sub = (fox.subscribe(t) for t in ("/robot_description", "/scene", "/tf", "/log"))
        urdf = fox.until(lambda: fox.json_messages(urdf_sub))[0][1]["data"]
        assert FIXTURE_MESH_URI in urdf
        assert b"board" in fox.until(lambda: fox.received(scene_sub))[0].payload
        status, error, data = fox.fetch_asset(FIXTURE_MESH_URI)
        assert (status, data) == (0, b"solid base\nendsolid base\n")
        assert fox.fetch_asset("package://fixture/none.stl")[0] == 1
        demo.MoveDistance(distance=0.05)
        transforms = fox.until(lambda: len(fox.received(tf_sub)) >= 10 and fox.received(tf_sub))
        assert all(b"base_link" in m.payload and b"world" in m.payload for m in transforms)
        assert len({m.payload for m in transforms}) > 5  # the base moved: the transforms differ
        logs = fox.until(lambda: len(fox.received(log_sub)) >= 2 and fox.received(log_sub))
        assert [log_entry(m.payload) for m in logs[:2]] == [("fixture view", "moving"), ("fixture view", "stopped")]
        xs = [frames(m.payload)["base_link"] for m in transforms]
        assert xs == sorted(xs) and xs[-1] > xs[0]  # the base's x: the demo's position


def test_the_urdf_and_the_static_scene_reach_a_client_that_subscribes_later():
    with demo_served("fox_latched", "--view", VIEW) as (demo, server, first):
        first.until(lambda: first.channel("/robot_description"))
        time.sleep(0.5)  # published at start, before anyone subscribed
        with FoxgloveClient.open(server.url) as late:
            urdf_sub, scene_sub = late.subscribe("/robot_description"), late.subscribe("/scene")
            assert "<robot" in late.until(lambda: late.json_messages(urdf_sub))[0][1]["data"]
            assert b"board" in late.until(lambda: late.received(scene_sub))[0].payload


def test_log_lines_of_the_run_folder_go_on_log_new_files_too(tmp_path):
    (tmp_path / "twin.log").write_text("twin: up\n")
    (tmp_path / "foxglove.log").write_text("foxglove: its own warning\n")  # the server's output: not twice
    with demo_served("fox_logs", "--log-dir", str(tmp_path)) as (demo, server, fox):
        sub = fox.subscribe("/log")
        fox.until(lambda: any(b"twin: up" in m.payload for m in fox.received(sub)))
        with (tmp_path / "twin.log").open("a") as f:
            f.write("twin: WARNING late tick\n")
        (tmp_path / "arm.log").write_text("up and running\npartial line without its end")
        fox.until(lambda: ("arm", "up and running") in {log_entry(m.payload) for m in fox.received(sub)})
        fox.until(lambda: any(b"late tick" in m.payload for m in fox.received(sub)))
        assert not any(b"partial line" in m.payload for m in fox.received(sub))  # sent once it ends
        assert not any(b"its own warning" in m.payload for m in fox.received(sub))


def test_channels_and_services_go_when_their_component_stops():
    ns = unique_ns("fox_gone")
    proc = start_host(DEMO, ns)
    client = genomz.connect(ns=ns)
    try:
        demo = client.component("demo", timeout=15)
        with served(ns) as server, FoxgloveClient.open(server.url) as fox:
            fox.until(lambda: fox.channel("/demo/Mobile") and fox.services)
            demo.kill()
            proc.wait(10)
            fox.until(lambda: not fox.channel("/demo/Mobile") and not fox.channel("/demo/genom_state")
                      and not fox.services)
            second = start_host(DEMO, ns)  # back: advertised again
            try:
                fox.until(lambda: fox.channel("/demo/Mobile") and fox.services, 30)
            finally:
                stop_host(second, client, "demo")
    finally:
        stop_host(proc, client, "demo")
        client.close()


HOSTILE = [
    b"", b"\xc1", b"\xff" * 100, msgpack.packb("not a sample"), msgpack.packb([1.0, 2]),
    msgpack.packb([float("nan"), 1, {}]), msgpack.packb(["t", 1, {}]), msgpack.packb([1.0, "seq", {}]),
    b"\x91" * 100_000 + b"\x00", msgpack.packb([1.0, 1, "x" * (2 << 20)]),
]
"""Not samples: refused, each counted."""
ODD = [msgpack.packb([1.0, 1, msgpack.ExtType(5, b"x")]), msgpack.packb([1.0, 1, {b"\xff": float("inf")}])]
"""Samples of values JSON lacks (an extension type, a bytes key, infinity): sent as JSON can have them."""


def test_hostile_samples_and_interfaces_never_kill_the_server():
    ns = unique_ns("fox_hostile")
    with hosted(DEMO, "demo", ns) as (client, demo, _), served(ns) as server, FoxgloveClient.open(server.url) as fox:
        sub, log = fox.subscribe("/demo/Mobile"), fox.subscribe("/log")
        evil_token = client.session.liveliness().declare_token(alive_key(ns, "evil"))
        evil_interface = client.session.declare_queryable(
            interface_key(ns, "evil"), lambda q: q.reply(q.key_expr, b"[[[[" * 1000))
        forger = client.session.declare_publisher(port_key(ns, "demo", "Mobile"))
        try:
            assert wait_for(lambda: forger.matching_status.matching, 10)  # the server listens
            for data in HOSTILE + ODD:
                forger.put(data)
            forger.put(pack_sample(1.0, 1, {"position": 7.5, "speed": 0.0}))
            fox.until(lambda: any(m.get("position") == 7.5 for _, m in fox.json_messages(sub)))
            values = [m for _, m in fox.json_messages(sub)]
            assert {"data": [5, "eA=="]} in values and {"b'\\xff'": None} in values
            demo.MoveDistance(distance=0.02)
            fox.until(lambda: any(0 < m.get("position", 0) < 0.1 for _, m in fox.json_messages(sub)))
            fox.until(lambda: any(b"component evil: interface is not JSON" in m.payload for m in fox.received(log)))
            assert server.proc.poll() is None
            assert not any(c["topic"].startswith("/evil/") for c in fox.channels.values())
        finally:
            forger.undeclare()
            evil_interface.undeclare()
            evil_token.undeclare()
        code, err = stop_server(server.proc)
    assert code == 0
    assert "demo/Mobile: a sample refused" in err and err.count("demo/Mobile: a sample refused") == 1
    assert "component evil: interface is not JSON" in err
    assert f"stopping: {len(HOSTILE)} samples refused\n" in err
    assert "Traceback" not in err


def run_verb(ns: str, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run(server_command(ns, *options), cwd=ROOT, env=server_env(), capture_output=True,
                          text=True, timeout=60)


def test_a_port_in_use_a_bad_view_or_log_folder_is_one_line_and_exit_2(tmp_path):
    ns = unique_ns("fox_errors")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = run_verb(ns, "--port", str(taken.getsockname()[1]))
    assert busy.returncode == 2 and busy.stdout == ""
    assert busy.stderr.startswith("genomz foxglove: cannot serve on 127.0.0.1:") and busy.stderr.count("\n") == 1
    no_view = run_verb(ns, "--port", "0", "--view", "no_such_view_module")
    assert no_view.returncode == 2 and "no_such_view_module" in no_view.stderr and no_view.stderr.count("\n") == 1
    not_a_view = run_verb(ns, "--port", "0", "--view", "json")
    assert not_a_view.returncode == 2 and "make_view" in not_a_view.stderr
    no_dir = run_verb(ns, "--port", "0", "--log-dir", str(tmp_path / "none"))
    assert no_dir.returncode == 2 and "not a folder" in no_dir.stderr
    assert "Traceback" not in busy.stderr + no_view.stderr + not_a_view.stderr + no_dir.stderr


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_it_prints_where_it_serves_and_stops_cleanly_on_a_signal(sig):
    ns = unique_ns("fox_signal")
    with socket.socket() as s:  # a free port, named: the line says it
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(server_command(ns, "--port", str(port)), cwd=ROOT, env=server_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == f"foxglove: serving ws://127.0.0.1:{port}\n"
        with FoxgloveClient.open(f"ws://127.0.0.1:{port}") as fox:
            fox.until(lambda: fox.server_info)
        proc.send_signal(sig)
        assert proc.wait(20) == 0
        assert proc.stderr.read() == ""
    finally:
        stop_processes([proc], [(signal.SIGKILL, 0.0)])
        proc.stdout.close()
        proc.stderr.close()


def test_transforms_carry_the_time_of_their_sample():
    with demo_served("fox_tf_time", "--view", VIEW) as (demo, server, fox):
        tf_sub, mobile_sub = fox.subscribe("/tf"), fox.subscribe("/demo/Mobile")
        demo.MoveDistance(distance=0.03)
        fox.until(lambda: len(fox.received(tf_sub)) >= 5 and len(fox.received(mobile_sub)) >= 5)
        tf_times = {m.log_time_ns for m in fox.received(tf_sub)}
        assert len(tf_times & {m.log_time_ns for m in fox.received(mobile_sub)}) >= 3
