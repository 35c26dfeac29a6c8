"""The live server's front door: the origins a browser may connect from, the services that stop
or rewire a component served only when the deployment allows them, a non-loopback address only
with --allow-remote, and handshakes that time out (docs/architecture.md, "Foxglove")."""

import socket
import subprocess
import time

import pytest
from websockets.exceptions import InvalidStatus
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
