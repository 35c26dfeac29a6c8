"""``[foxglove] port``: the launcher serves the deployment to Foxglove while it runs, says where,
and stops the server with the deployment."""

import json
import os
import shutil
import socket
import subprocess
import sys

import pytest

from genomz.deploy.network import free_port
from tests.genomz.deploy.test_launch import TWO_PROCESSES, assert_all_gone, start_launch, stop_launch, summary, write
from tests.support import ROOT, unique_ns, wait_for

DEMO = ROOT / "deploy" / "demo.toml"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
"""What a Foxglove client offers (foxglove-sdk 0.30 serves the first)."""


def port_is_free(port: int) -> bool:
    """Whether nothing listens on ``port`` (our closed connection may hold it in TIME_WAIT)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def channels_served(address: str, wanted: str, timeout_s: float, **options) -> tuple[dict, set[str]]:
    """A Foxglove WebSocket client's view: the server's info, and the topics advertised until
    ``wanted`` is among them (or ``timeout_s`` passed)."""
    from websockets.sync.client import connect

    topics: set[str] = set()
    with connect(address, subprotocols=SUBPROTOCOLS, open_timeout=timeout_s, **options) as ws:
        info = json.loads(ws.recv(timeout=timeout_s))
        while wanted not in topics:
            message = ws.recv(timeout=timeout_s)
            if isinstance(message, str) and json.loads(message).get("op") == "advertise":
                topics |= {c["topic"] for c in json.loads(message)["channels"]}
    return info, topics


def test_the_launcher_serves_the_deployment_to_foxglove_and_stops_the_server_with_it(tmp_path):
    pytest.importorskip("genomz.cli.foxglove", reason="the genomz foxglove verb (fox-live) is not in this tree")
    pytest.importorskip("websockets")
    ns, port = unique_ns("launch_fox"), free_port()
    path = tmp_path / "demo.toml"
    path.write_text(DEMO.read_text() + f"\n[foxglove]\nport = {port}\n")
    proc = start_launch(path, tmp_path / "run", "--ns", ns, "--set", "mission=null")
    try:
        assert wait_for((tmp_path / "run" / "status.json").exists, 90)  # all up, the server serving
        info, topics = channels_served(f"ws://127.0.0.1:{port}", "/demo/Mobile", 30.0)
        assert info["op"] == "serverInfo" and "/demo/Mobile" in topics
    finally:
        out = stop_launch(proc)
    assert f"foxglove: ws://127.0.0.1:{port} (open it in Foxglove: Open connection, Foxglove WebSocket)" in out
    s = summary(tmp_path / "run")
    assert s["foxglove"]["address"] == f"ws://127.0.0.1:{port}" and s["foxglove"]["exit"] == 0, s["foxglove"]
    assert_all_gone(s)
    assert wait_for(lambda: port_is_free(port), 10)  # stopped with the deployment
    assert "foxglove: serving ws://127.0.0.1:" in (tmp_path / "run" / "foxglove.log").read_text()


def test_a_foxglove_server_that_fails_to_start_fails_the_launch_and_stops_what_started(tmp_path):
    pytest.importorskip("genomz.cli.foxglove", reason="the genomz foxglove verb (fox-live) is not in this tree")
    views = tmp_path / "views"
    views.mkdir()
    (views / "broken_view.py").write_text("def make_view(deployment):\n    raise RuntimeError('no robot here')\n")
    port = free_port()
    path = write(tmp_path, "d.toml", TWO_PROCESSES.format(ns=unique_ns("launch_fox_broken"))
                 + f'[foxglove]\nport = {port}\nview = "broken_view"\n')
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "launch", str(path), "--run-dir", str(tmp_path / "run")],
                         cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, PYTHONPATH=str(views)))
    assert out.returncode == 3, out.stdout + out.stderr
    assert f"launch failed: the Foxglove server on 127.0.0.1:{port} exited with 2 before serving\n" in out.stdout
    assert "make_view failed: RuntimeError: no robot here" in out.stdout  # its last log lines
    assert "mission:" not in out.stdout  # nothing ran
    s = summary(tmp_path / "run")
    assert s["exit_code"] == 3 and set(s["processes"]) == {"first", "second"}
    assert_all_gone(s)  # what had started is stopped


SECURED_FOXGLOVE = ROOT / "tests" / "fixtures" / "deploy" / "foxglove_secured.toml"


def handshake_status(url: str) -> int:
    from websockets.exceptions import InvalidMessage, InvalidStatus
    from websockets.sync.client import connect

    try:
        with connect(url, subprotocols=SUBPROTOCOLS, open_timeout=30):
            return 101
    except InvalidStatus as e:
        return e.response.status_code
    except (InvalidMessage, OSError):  # no HTTP answer (a TLS server, say)
        return 0


def environ_of_the_server(run_dir) -> dict[str, str]:
    """The environment of the Foxglove server the launcher started for ``run_dir``."""
    for proc in os.listdir("/proc"):
        try:
            cmdline = open(f"/proc/{proc}/cmdline", "rb").read().split(b"\0")
            if b"foxglove" in cmdline and str(run_dir / "foxglove-tokens").encode() in cmdline:
                return dict(e.split("=", 1) for e in open(f"/proc/{proc}/environ").read().split("\0") if "=" in e)
        except OSError:
            continue
    raise AssertionError("no Foxglove server found")


def test_under_an_acl_a_client_gets_its_tokens_user_rights_and_nothing_without_one(tmp_path):
    pytest.importorskip("websockets")
    from tests.genomz.foxglove.foxglove_client import FoxgloveClient

    port, run = free_port(), tmp_path / "run"
    proc = start_launch(SECURED_FOXGLOVE, run, "--ns", unique_ns("launch_fox_acl"), "--set", f"foxglove.port={port}")
    url = f"ws://127.0.0.1:{port}"
    try:
        assert wait_for((run / "status.json").exists, 90)
        tokens = dict(line.split() for line in (run / "foxglove-tokens").read_text().splitlines())
        assert set(tokens) == {"operator", "viewer"} and (run / "foxglove-tokens").stat().st_mode & 0o077 == 0
        assert environ_of_the_server(run)["GENOMZ_ZENOH_USER"] == "genomz-foxglove"  # not the components' account
        assert handshake_status(url) == 401  # no token: reads nothing, calls nothing
        assert handshake_status(f"{url}/?token=not-{tokens['viewer']}") == 401
        with FoxgloveClient.open(f"{url}/?token={tokens['viewer']}") as viewer:
            viewer.until(lambda: viewer.channel("/demo/Mobile"), 30)  # it reads
            assert "services" not in viewer.server_info["capabilities"]
            forged = viewer.call_by_id(range(1, 40), {"speed": 0.3})  # calls by guessed ids: all refused
            assert all("not yours to call" in reply["failure"] for reply in forged)
            assert viewer.services == {}
        with FoxgloveClient.open(f"{url}/?token={tokens['operator']}") as operator:
            names = operator.until(lambda: {s["name"] for s in operator.services.values()} >= {"/demo/GetSpeed"}
                                   and {s["name"] for s in operator.services.values()}, 30)
            assert "/demo/kill" in names  # allowed by the deployment, to a user who may call
            assert operator.call("/demo/SetSpeed", {"speed": 0.2}) == {"output": None}  # through the router's ACL
            assert operator.call("/demo/GetSpeed", {}) == {"output": {"speed": 0.2}}
    finally:
        out = stop_launch(proc)
    assert f"foxglove: {url}/?token={tokens['viewer']} (open it in Foxglove" in out


@pytest.mark.skipif(not shutil.which("openssl"), reason="needs the openssl command to make certificates")
def test_where_the_router_has_tls_the_server_serves_wss_with_its_certificate(tmp_path):
    pytest.importorskip("websockets")
    import ssl

    from tests.genomz.deploy.test_launch import make_certificates

    make_certificates(tmp_path)
    port, run = free_port(), tmp_path / "run"
    path = tmp_path / "tls.toml"
    path.write_text(f'namespace = "launch_fox_tls"\n[zenoh]\nrouter = true\n[zenoh.tls]\n'
                    f'listen_certificate = "router.pem"\nlisten_private_key = "router.key"\n'
                    f'root_ca_certificate = "ca.pem"\n[component.demo]\nspec = "{ROOT / "components" / "demo.py"}"\n'
                    f'[foxglove]\nport = {port}\n')
    proc = start_launch(path, run, "--ns", unique_ns("launch_fox_tls"))
    try:
        assert wait_for((run / "status.json").exists, 90)
        trusting = ssl.create_default_context(cafile=str(tmp_path / "ca.pem"))
        info, topics = channels_served(f"wss://127.0.0.1:{port}", "/demo/Mobile", 30.0, ssl=trusting)
        assert info["op"] == "serverInfo"
        assert handshake_status(f"ws://127.0.0.1:{port}") != 101  # no plain WebSocket beside it
        with socket.create_connection(("127.0.0.1", port), timeout=30) as silent:  # no TLS hello: closed
            assert silent.recv(1024) == b""
    finally:
        out = stop_launch(proc)
    assert f"foxglove: wss://127.0.0.1:{port} (open it in Foxglove" in out
