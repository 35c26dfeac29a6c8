"""The live server's front door: the origins a browser may connect from, the services that stop
or rewire a component served only when the deployment allows them, a non-loopback address only
with --allow-remote, and handshakes that time out (docs/architecture.md, "Foxglove")."""

import contextlib
import os
import socket
import subprocess
import time

import pytest
from websockets.exceptions import ConnectionClosed, InvalidMessage, InvalidStatus
from websockets.sync.client import connect

from genomz.foxglove.door import HANDSHAKE_TIMEOUT_S
from tests.genomz.foxglove.foxglove_client import SUBPROTOCOLS, FoxgloveClient, server_command, server_env
from tests.genomz.foxglove.test_server import demo_served, served
from tests.support import ROOT, unique_ns


def status_of_handshake(url: str, **options) -> int:
    """101 when the server took the connection, else the HTTP status it refused it with."""
    try:
        with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=20, **options) as ws:
            ws.recv(timeout=20)  # its serverInfo
            return 101
    except InvalidStatus as e:
        return e.response.status_code
    except (InvalidMessage, OSError):  # not an HTTP server there
        return 0


def host_of(url: str) -> tuple[str, int]:
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    return host, int(port)


def test_a_foreign_origin_is_refused_at_the_handshake_the_foxglove_app_and_native_clients_are_not():
    with served(unique_ns("fox_origin"), "--origin", "http://lab.example:8080") as server:
        assert status_of_handshake(server.url, origin="http://evil.example") == 403
        assert status_of_handshake(server.url, origin="http://127.0.0.1:8765") == 403  # a page served locally
        assert status_of_handshake(server.url, additional_headers={"Origin": "null"}) == 101  # the desktop app
        assert status_of_handshake(server.url, origin="https://app.foxglove.dev") == 101
        assert status_of_handshake(server.url, origin="http://lab.example:8080") == 101
        assert status_of_handshake(server.url) == 101  # no Origin: a native client


def test_kill_and_connect_port_are_not_served_by_default():
    with demo_served("fox_nokill") as (demo, server, fox):
        names = fox.until(lambda: {s["name"] for s in fox.services.values()} >= {"/demo/SetSpeed"}
                          and {s["name"] for s in fox.services.values()})
        assert "/demo/kill" not in names and "/demo/connect_port" not in names
        assert "/demo/abort_activity" in names
        assert demo.port("Mobile").read() is not None  # still there


def test_kill_is_served_when_the_deployment_allows_it_and_a_denied_service_is_not(tmp_path):
    deployment = tmp_path / "allow_kill.toml"
    deployment.write_text(f'namespace = "ignored"\n[component.demo]\nspec = "{ROOT / "components" / "demo.py"}"\n'
                          '[foxglove]\nservices = {allow = ["demo/kill"], deny = ["GetSpeed"]}\n')
    with demo_served("fox_kill", "--deployment", str(deployment)) as (demo, server, fox):
        names = fox.until(lambda: "/demo/kill" in {s["name"] for s in fox.services.values()}
                          and {s["name"] for s in fox.services.values()})
        assert "/demo/GetSpeed" not in names and "/demo/connect_port" not in names
        fox.call("/demo/kill", {})
        fox.until(lambda: not fox.channel("/demo/Mobile"), 30)  # the component went


def run_verb(*options: str) -> subprocess.CompletedProcess:
    return subprocess.run(server_command(unique_ns("fox_remote"), "--port", "0", *options), cwd=ROOT,
                          env=server_env(), capture_output=True, text=True, timeout=60)


def test_a_non_loopback_address_is_refused_without_allow_remote():
    out = run_verb("--host", "0.0.0.0")
    assert out.returncode == 2 and out.stdout == ""
    assert out.stderr.strip().splitlines() == [
        "genomz foxglove: --host 0.0.0.0 is not a loopback address: other hosts could connect; "
        "add --allow-remote ([foxglove] allow_remote = true) if that is meant"]


def test_with_allow_remote_it_serves_and_warns():
    ns = unique_ns("fox_remote_ok")
    with served(ns, "--host", "0.0.0.0", "--allow-remote") as server:
        port = host_of(server.url)[1]
        assert status_of_handshake(f"ws://127.0.0.1:{port}") == 101
        server.proc.send_signal(2)
        _, err = server.proc.communicate(timeout=30)
    assert "warning: serving on 0.0.0.0, which other hosts may reach" in err


def test_a_half_open_connection_is_closed_after_the_handshake_timeout():
    with served(unique_ns("fox_halfopen")) as server:
        sockets = [socket.create_connection(host_of(server.url), timeout=30) for _ in range(20)]
        try:
            for s in sockets:
                s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n")  # never finished
            started = time.monotonic()
            for s in sockets:
                assert s.recv(1024) == b""  # closed by the server (the 30 s timeout would raise)
            assert time.monotonic() - started < HANDSHAKE_TIMEOUT_S + 20
        finally:
            for s in sockets:
                s.close()
        with FoxgloveClient.open(server.url) as fox:  # and it serves on
            fox.until(lambda: fox.server_info)


def listening_ports(pid: int) -> set[int]:
    """The TCP ports process ``pid`` listens on (its sockets' inodes in /proc/net/tcp{,6})."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(OSError):
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for line in f.readlines()[1:]:
                fields = line.split()
                if fields[3] == "0A" and fields[9] in inodes:  # LISTEN
                    ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def test_the_server_listens_on_its_one_port_only_there_is_no_way_around_the_door():
    with demo_served("fox_oneport") as (demo, server, fox):
        fox.until(lambda: fox.channel("/demo/Mobile") and fox.services)
        others = listening_ports(server.proc.pid) - {host_of(server.url)[1]}  # zenoh's (peer mode)
        assert [port for port in others if status_of_handshake(f"ws://127.0.0.1:{port}") != 0] == []


def test_hostile_frames_are_dropped_and_the_server_serves_on():
    with demo_served("fox_frames") as (demo, server, fox):
        fox.until(lambda: fox.channel("/demo/Mobile"))
        channel = fox.channel("/demo/Mobile")["id"]
        for frame in ["not json", "[]", '{"op": "subscribe", "subscriptions": [{"id": -1, "channelId": 999}]}',
                      '{"op": "subscribe", "subscriptions": "all"}', '{"op": "advertise", "channels": []}',
                      '{"op": "getParameters", "parameterNames": []}', b"\x01garbage", b"\x02short",
                      '{"op": "subscribe", "subscriptions": [{"id": 5, "channelId": %d}, {"id": 6, "channelId": %d}]}'
                      % (channel, channel), '{"op": "fetchAsset", "uri": 5, "requestId": 1}']:
            fox.ws.send(frame)
        time.sleep(0.5)  # the subscriptions taken
        demo.MoveDistance(distance=0.02, wait=False)
        assert fox.until(lambda: [m for m in fox.messages if m.subscription == 5])  # the good one served
        assert not [m for m in fox.messages if m.subscription == 6]  # a channel once per client
        with pytest.raises(ConnectionClosed):  # a frame over 1 MiB ends that client only
            fox.ws.send(b"\x02" + bytes(2 << 20))
            end = time.monotonic() + 20
            while time.monotonic() < end:
                fox.ws.recv(timeout=20)
        with FoxgloveClient.open(server.url) as again:
            again.until(lambda: again.channel("/demo/Mobile"))


def test_tokens_without_a_deployment_acl_are_a_usage_error(tmp_path):
    tokens = tmp_path / "tokens"
    tokens.write_text("viewer abc\n")
    out = run_verb("--tokens", str(tokens))
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        f"genomz foxglove: --tokens {tokens}: tokens need a --deployment with an ACL ([zenoh.acl])"]


def test_the_command_line_allows_and_denies_services_too():
    with demo_served("fox_flags", "--allow-service", "connect_port", "--deny-service", "demo/GetSpeed") as (_, _s, fox):
        names = fox.until(lambda: "/demo/connect_port" in {s["name"] for s in fox.services.values()}
                          and {s["name"] for s in fox.services.values()})
        assert "/demo/kill" not in names and "/demo/GetSpeed" not in names and "/demo/SetSpeed" in names
    out = run_verb("--allow-service", "kill now")
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "genomz foxglove: --allow-service 'kill now': expected SERVICE or COMPONENT/SERVICE"]
