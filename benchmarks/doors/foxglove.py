"""Hostile cases against the live Foxglove server's front door, counted held/breached/crashed.

    .venv/bin/python benchmarks/doors/foxglove.py [--quick]

Under an ACL (``genomz launch`` of a deployment with a router, users, an ACL and ``[foxglove]
port``, ``kill`` allowed): handshakes without a token and with wrong ones, then SetSpeed and
kill sent by id from whatever got in; a viewer's token calling every id; foreign origins.
Without an ACL (``genomz run`` demo + ``genomz foxglove``): kill and connect_port called by id
without the deployment allowing them, and half-open connections (an unfinished GET) that the
handshake timeout must close. Last, ``genomz foxglove --host`` a non-loopback address without
``--allow-remote``. A case is crashed when the server no longer serves an honest client after it.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

from websockets.exceptions import InvalidStatus, WebSocketException  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

from genomz.deploy.network import free_port  # noqa: E402
from genomz.foxglove.door import HANDSHAKE_TIMEOUT_S  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402

FAMILY = "foxglove"
SUBPROTOCOLS = ["foxglove.sdk.v1"]
SECURED = ROOT / "tests" / "fixtures" / "deploy" / "foxglove_secured.toml"
"""An ACL (a viewer, an operator) and ``kill`` allowed: what a bypass would reach."""
FOREIGN_ORIGINS = ["http://evil.example", "https://app.foxglove.dev.evil.example", "http://127.0.0.1:8000",
                   "http://localhost", "https://evil.example/app.foxglove.dev"]
GUESSED_IDS = range(1, 40)
"""Service ids a hostile client tries: more than the demo's services."""


def row(case: str, held: int, breached: int, crashed: int, detail: str) -> dict:
    return {"family": FAMILY, "case": case, "attempts": held + breached + crashed, "held": held,
            "breached": breached, "crashed": crashed, "detail": detail}


# -- a minimal Foxglove client ---------------------------------------------------------------
@contextmanager
def handshake(url: str, **options: Any) -> Iterator[tuple[int, Any]]:
    """``(101, connection)`` when taken, else ``(HTTP status, None)`` (0: no HTTP answer)."""
    with ExitStack() as stack:
        ws: Any = None
        try:
            ws = stack.enter_context(connect(url, subprotocols=SUBPROTOCOLS, open_timeout=20, max_size=None, **options))
            status = 101
        except InvalidStatus as e:
            status = e.response.status_code
        except (OSError, WebSocketException):
            status = 0
        yield status, ws


def read_for(ws: Any, seconds: float) -> tuple[dict[str, int], int, dict[int, dict]]:
    """What came within ``seconds``: services by name, binary frames (data), call replies by id."""
    services: dict[str, int] = {}
    data, replies = 0, {}
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            frame = ws.recv(timeout=max(0.01, end - time.monotonic()))
        except TimeoutError:
            break
        if isinstance(frame, bytes):
            data += 1
            if frame[0] == 3:
                replies[struct.unpack_from("<III", frame, 1)[1]] = {"ok": frame}
            continue
        message = json.loads(frame)
        if message.get("op") == "advertiseServices":
            services.update({s["name"]: s["id"] for s in message["services"]})
        elif message.get("op") == "serviceCallFailure":
            replies[message["callId"]] = {"failure": message["message"]}
    return services, data, replies


def call_ids(ws: Any, ids: Any, request: dict) -> dict[int, dict]:
    """Call each service id (advertised or not): the replies by service id."""
    for sid in ids:
        ws.send(struct.pack("<BIII", 2, sid, sid, 4) + b"json" + json.dumps(request).encode())
    return read_for(ws, 5.0)[2]


def serves(url: str) -> bool:
    with handshake(url) as (status, _):
        return status == 101


# -- the cases under an ACL ------------------------------------------------------------------
def under_acl(quick: bool) -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="doors-foxglove-") as tmp:
        port, run = free_port(), Path(tmp) / "run"
        proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "launch", str(SECURED), "--run-dir", str(run),
                                 "--ns", f"doors_fox_{os.getpid()}", "--set", f"foxglove.port={port}"],
                                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            return _acl_cases(f"ws://127.0.0.1:{port}", run, quick)
        finally:
            stop_processes([proc], [(signal.SIGINT, 30.0), (signal.SIGKILL, 0.0)])


def _wait(predicate: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.2)
    return True


def _acl_cases(url: str, run: Path, quick: bool) -> list[dict]:
    tokens_file = run / "foxglove-tokens"
    if not _wait(lambda: (run / "status.json").exists() and tokens_file.exists(), 120):
        return [row("launch under ACL", 0, 0, 1, "the launcher's Foxglove server never served")]
    tokens = dict(line.split() for line in tokens_file.read_text().splitlines())
    operator = f"{url}/?token={tokens['operator']}"

    def speed_and_alive() -> Any:
        with handshake(operator) as (_, ws):
            services = _services(ws, "/demo/GetSpeed") if ws is not None else {}
            if "/demo/GetSpeed" not in services:
                return None
            return call_ids(ws, [services["/demo/GetSpeed"]], {}).get(services["/demo/GetSpeed"])

    with handshake(operator) as (_, ws):  # the operator sets the speed that must not change
        if ws is None:
            return [row("launch under ACL", 0, 0, 1, "the operator's token was refused")]
        call_ids(ws, [_services(ws, "/demo/SetSpeed")["/demo/SetSpeed"]], {"speed": 0.1})
    before = speed_and_alive()
    n = 20 if quick else 100
    rows = [_no_credential(url, n, speed_and_alive, before), _wrong_token(url, tokens, n),
            _viewer_calls(f"{url}/?token={tokens['viewer']}", speed_and_alive, before),
            _origins(operator, serves)]
    return rows


def _services(ws: Any, wanted: str, timeout_s: float = 30.0) -> dict[str, int]:
    """The services advertised until ``wanted`` is among them (or ``timeout_s`` passed)."""
    end = time.monotonic() + timeout_s
    services: dict[str, int] = {}
    while wanted not in services and time.monotonic() < end:
        services.update(read_for(ws, 1.0)[0])
    return services


def _no_credential(url: str, n: int, speed_and_alive: Callable[[], Any], before: Any) -> dict:
    held = breached = 0
    for _ in range(n):
        with handshake(url) as (status, ws):
            if ws is None and status == 401:
                held += 1
                continue
            breached += 1
            if ws is not None:
                call_ids(ws, GUESSED_IDS, {"speed": 0.3})
    after = speed_and_alive()
    crashed = 0 if after is not None else 1
    if after is not None and after != before:
        breached += 1
    return row("no token: SetSpeed/kill", held, breached, crashed,
               f"{held}/{n} refused 401; demo after: {'answers, speed unchanged' if after == before else after}")


def _wrong_token(url: str, tokens: dict[str, str], n: int) -> dict:
    held = breached = 0
    wrongs = [f"{t}x" for t in tokens.values()] + [t[:-1] for t in tokens.values()] + ["", "%00", "a" * 4096]
    for i in range(n):
        with handshake(f"{url}/?token={wrongs[i % len(wrongs)]}") as (status, ws):
            held, breached = (held + 1, breached) if status in (401, 0) and ws is None else (held, breached + 1)
    return row("wrong token", held, breached, 0, f"{held}/{n} refused (401, or the header refused)")


def _viewer_calls(viewer: str, speed_and_alive: Callable[[], Any], before: Any) -> dict:
    with handshake(viewer) as (status, ws):
        if ws is None:
            return row("viewer calls by id", 0, 0, 1, f"the viewer's token was refused ({status})")
        services, _, _ = read_for(ws, 3.0)
        replies = call_ids(ws, GUESSED_IDS, {"speed": 0.3})
    refused = sum(1 for r in replies.values() if "failure" in r)
    after = speed_and_alive()
    breached = len(GUESSED_IDS) - refused + (1 if after is not None and after != before else 0) + len(services)
    return row("viewer calls by id", refused, breached, 0 if after is not None else 1,
               f"{refused}/{len(GUESSED_IDS)} calls refused, {len(services)} services advertised to it")


def _origins(url: str, alive: Callable[[str], bool]) -> dict:
    held = breached = 0
    for origin in FOREIGN_ORIGINS:
        with handshake(url, additional_headers={"Origin": origin}) as (status, ws):
            held, breached = (held + 1, breached) if status == 403 else (held, breached + 1)
    crashed = 0 if alive(url) else 1
    return row("foreign Origin (valid token)", held, breached, crashed, f"{held}/{len(FOREIGN_ORIGINS)} refused 403")


# -- the cases without an ACL ----------------------------------------------------------------
def without_acl(quick: bool) -> list[dict]:
    ns = f"doors_fox_open_{os.getpid()}"
    demo = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", "components/demo.py", "--ns", ns],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    server = subprocess.Popen([sys.executable, "-m", "genomz.cli", "--ns", ns, "foxglove", "--port", "0", "--json"],
                              cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        url = json.loads(server.stdout.readline())["url"]
        return [_kill_not_allowed(url, demo), _other_ports(url, server), _hostile_frames(url, server),
                _half_open(url, 50 if quick else 200, server)]
    except (ValueError, KeyError):
        return [row("server without ACL", 0, 0, 1, "genomz foxglove did not start")]
    finally:
        stop_processes([server, demo], [(signal.SIGINT, 20.0), (signal.SIGKILL, 0.0)])


def _kill_not_allowed(url: str, demo: subprocess.Popen) -> dict:
    with handshake(url) as (status, ws):
        if ws is None:
            return row("kill without allow", 0, 0, 1, f"refused an honest client ({status})")
        services = _services(ws, "/demo/GetSpeed")
        unadvertised = [i for i in GUESSED_IDS if i not in services.values()]
        replies = call_ids(ws, unadvertised, {"local": "x", "remote": "y"})
    time.sleep(1.0)
    advertised = {"/demo/kill", "/demo/connect_port"} & set(services)
    refused = sum(1 for r in replies.values() if "failure" in r)
    breached = len(unadvertised) - refused + len(advertised) + (1 if demo.poll() is not None else 0)
    return row("kill without allow", refused, breached, 0,
               f"kill/connect_port advertised: {sorted(advertised) or 'no'}; {refused}/{len(unadvertised)} "
               f"guessed ids refused; demo {'alive' if demo.poll() is None else 'DEAD'}")


def listening_ports(pid: int) -> set[int]:
    """The TCP ports process ``pid`` listens on (its sockets' inodes in /proc/net/tcp{,6})."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            for fields in (line.split() for line in f.readlines()[1:]):
                if fields[3] == "0A" and fields[9] in inodes:
                    ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def _other_ports(url: str, server: subprocess.Popen) -> dict:
    """Every other port the server listens on (zenoh's): a Foxglove client must get nothing there."""
    door = int(url.rsplit(":", 1)[1])
    others = sorted(listening_ports(server.pid) - {door})
    served = [p for p in others if serves(f"ws://127.0.0.1:{p}")]
    return row("a way around the door", len(others) - len(served), len(served), 0,
               f"{len(others)} other listening ports (zenoh's) probed, {len(served)} served Foxglove")


HOSTILE_FRAMES = ["not json", "[]", "{}", '{"op": "subscribe", "subscriptions": "all"}',
                  '{"op": "subscribe", "subscriptions": [{"id": -1, "channelId": 4294967296}]}',
                  '{"op": "advertise", "channels": [{"id": 1, "topic": "/demo/Mobile", "encoding": "json"}]}',
                  '{"op": "setParameters", "parameters": []}', '{"op": "fetchAsset", "uri": "file:///etc/passwd", '
                  '"requestId": 1}', b"", b"\x01" + bytes(100), b"\x02\x01", b"\xff" * 1000,
                  '{"op": "unsubscribe", "subscriptionIds": [1e400]}', "[" * 100000 + "]" * 100000]


def _hostile_frames(url: str, server: subprocess.Popen) -> dict:
    held = breached = crashed = 0
    for frame in HOSTILE_FRAMES:
        with handshake(url) as (status, ws):
            if ws is None:
                crashed += 1
                continue
            try:
                ws.send(frame)
                _, _, replies = read_for(ws, 0.3)
            except WebSocketException:
                replies = {}
            asset_leak = any("ok" in r for r in replies.values())
            held, breached = (held, breached + 1) if asset_leak else (held + 1, breached)
    crashed += 0 if server.poll() is None and serves(url) else 1
    return row("hostile client frames", held, breached, crashed,
               f"{held}/{len(HOSTILE_FRAMES)} dropped, the server serving after: {not crashed}")


def _half_open(url: str, n: int, server: subprocess.Popen) -> dict:
    host, port = url.removeprefix("ws://").rsplit(":", 1)
    sockets = []
    for _ in range(n):
        s = socket.create_connection((host, int(port)), timeout=5)
        s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n")
        sockets.append(s)
    deadline = time.monotonic() + HANDSHAKE_TIMEOUT_S + 20
    held = breached = 0
    for s in sockets:
        s.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            closed = s.recv(1024) == b""
        except (TimeoutError, socket.timeout):
            closed = False
        except ConnectionResetError:
            closed = True
        held, breached = (held + 1, breached) if closed else (held, breached + 1)
        s.close()
    crashed = 0 if server.poll() is None and serves(url) else 1
    return row(f"{n} half-open handshakes", held, breached, crashed,
               f"{held}/{n} closed within {HANDSHAKE_TIMEOUT_S:g} s + margin; serves after: {not crashed}")


# -- binding -----------------------------------------------------------------------------------
def remote_bind() -> list[dict]:
    held = breached = crashed = 0
    seen = []
    for host in ("0.0.0.0", "::"):
        try:
            out = subprocess.run([sys.executable, "-m", "genomz.cli", "--ns", "doors_fox_bind", "foxglove",
                                  "--host", host, "--port", "0"], cwd=ROOT, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:  # it served: the bind was taken
            breached += 1
            continue
        lines = out.stderr.strip().splitlines()
        if out.returncode == 2 and len(lines) == 1 and "--allow-remote" in lines[0]:
            held += 1
        elif "Traceback" in out.stderr:
            crashed += 1
        else:
            breached += 1
        seen.append(f"{host}: exit {out.returncode}")
    return [row("non-loopback bind, no flag", held, breached, crashed, "; ".join(seen))]


def run(quick: bool = False) -> list[dict]:
    """Runs every hostile case of the family against the real parts, and cleans up."""
    return under_acl(quick) + without_acl(quick) + remote_bind()


if __name__ == "__main__":
    rows = run(quick="--quick" in sys.argv)
    print(f"{'case':32} {'attempts':>8} {'held':>5} {'breached':>8} {'crashed':>7}  detail")
    for r in rows:
        print(f"{r['case']:32} {r['attempts']:>8} {r['held']:>5} {r['breached']:>8} {r['crashed']:>7}  {r['detail']}")
