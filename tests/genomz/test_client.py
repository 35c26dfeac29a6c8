"""The Python client against real components in other processes: replies, request handles, and
what it says when nothing answers."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from typing import Iterator

import pytest

import genomz
from genomz.client import BadInput, Interrupted, NoAnswer, RemoteError
from genomz.interface import Interface
from tests.support import DEMO, ROOT, hosted, unique_ns

TOKEN_ONLY = """
import sys
from genomz.transport import alive_key, open_session
session = open_session()
token = session.liveliness().declare_token(alive_key(sys.argv[1], "mute"))
print("ready", flush=True)
sys.stdin.read()
token.undeclare()
session.close()
"""


@contextlib.contextmanager
def script_process(script: str, *args: str) -> Iterator[list[str]]:
    """``script`` run in a process of its own with ``args``, once it says ready; ended (its
    stdin closed) on the way out, what it printed after ``ready`` then in the list yielded."""
    proc = subprocess.Popen([sys.executable, "-c", script, *args], cwd=ROOT, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    said: list[str] = []
    try:
        assert proc.stdout.readline().strip() == "ready"
        yield said
    finally:
        proc.stdin.close()
        proc.wait(10)
        said += proc.stdout.read().split()
        proc.stdout.close()


@pytest.fixture(scope="module")
def demo():
    with hosted(DEMO, "demo", unique_ns("client")) as (client, proxy, _):
        yield client, proxy


def test_a_missing_component_is_said_not_running_or_denied():
    ns = unique_ns("client_none")
    with genomz.connect(ns=ns) as client:
        with pytest.raises(NoAnswer) as e:
            client.component("ghost", timeout=0.5)
    assert str(e.value) == f"no component 'ghost' in namespace {ns!r} (not running, or access denied)"


def test_a_component_alive_but_silent_is_said_alive_and_maybe_denied():
    ns = unique_ns("client_mute")
    with script_process(TOKEN_ONLY, ns), genomz.connect(ns=ns) as client:
        client.wait_alive("mute", timeout=15)
        with pytest.raises(NoAnswer) as e:
            client.interface("mute", timeout=0.5)
    assert str(e.value) == (f"component 'mute' in namespace {ns!r} is alive but did not answer "
                            f"its interface query (access denied?)")


def test_attributes_answer_their_outputs_and_exceptions_come_typed(demo):
    _, proxy = demo
    assert proxy.SetSpeed(speed=0.5) is None
    assert proxy.GetSpeed() == {"speed": 0.5}
    with pytest.raises(RemoteError) as thrown:
        proxy.SetSpeed(speed=5.0)
    assert (thrown.value.name, thrown.value.detail) == ("demo::bad_speed", {"speed": 5.0})
    with pytest.raises(BadInput) as bad:
        proxy.SetSpeed(speed="fast")
    assert bad.value.detail["field"] == "speed"
    with pytest.raises(AttributeError, match="demo has no service 'Fly'"):
        proxy.Fly


def test_an_activity_gives_a_request_whose_wait_returns_its_outputs(demo):
    _, proxy = demo
    proxy.SetSpeed(speed=1.0)
    rq = proxy.GotoPosition(position=0.0)
    assert rq.wait(timeout=30) == {"position": 0.0} and rq.status == "done"
    rq = proxy.MoveDistance(distance=0.1, wait=False)
    assert isinstance(rq.id, int)
    assert rq.wait(timeout=30) == pytest.approx({"position": 0.1})
    assert rq.poll()["status"] == "done"


def test_another_client_waits_for_an_activity_by_id_and_sees_it_interrupted(demo):
    client, proxy = demo
    proxy.SetSpeed(speed=0.1)
    first = proxy.MoveDistance(distance=5.0, wait=False)
    with genomz.connect(ns=client.ns) as other:
        handle = other.component("demo").request(first.id)
        with pytest.raises(TimeoutError, match=f"demo activity {first.id} still"):
            handle.wait(timeout=0.3)
        proxy.Stop()
        with pytest.raises(Interrupted) as e:
            handle.wait(timeout=30)
    assert e.value.detail == {"by": "Stop"}


def test_an_aborted_activity_ends_interrupted(demo):
    _, proxy = demo
    proxy.SetSpeed(speed=0.1)
    rq = proxy.MoveDistance(distance=5.0, wait=False)
    rq.abort()
    with pytest.raises(Interrupted):
        rq.wait(timeout=30)


RESULT_ANSWERER = """
import sys
from genomz.transport import alive_key, open_session, result_key
from genomz.types import encode
ns, answer_from, with_token = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "token"
session = open_session()
queries = []
def on_query(query):
    queries.append(query)
    if not answer_from or len(queries) < answer_from:
        return  # held past the caller's deadline, as a housekeeping that comes late (or never)
    query.reply(query.key_expr, encode({"status": "done", "id": 1, "output": {"n": len(queries)}}))
    query.drop()
queryable = session.declare_queryable(result_key(ns, "late", 1), on_query)
# after the queryable: a client that sees the token reaches the queryable; "witness" only says so
token = session.liveliness().declare_token(alive_key(ns, "late" if with_token else "witness"))
print("ready", flush=True)
sys.stdin.read()
print(len(queries), flush=True)
queryable.undeclare()
token.undeclare()
session.close()
"""


def test_a_wait_whose_held_status_query_goes_unanswered_asks_again_and_gets_the_end():
    ns = unique_ns("client_late")
    with script_process(RESULT_ANSWERER, ns, "2", "token"), genomz.connect(ns=ns) as client:
        client.wait_alive("late", timeout=15)
        proxy = genomz.client.ComponentProxy(client, "late", Interface("late"))
        assert proxy.request(1).wait(timeout=30) == {"n": 2}


def test_a_wait_on_a_component_gone_ends_at_its_first_unanswered_query():
    ns = unique_ns("client_gone")
    with script_process(RESULT_ANSWERER, ns, "0", "none") as said, genomz.connect(ns=ns) as client:
        client.wait_alive("witness", timeout=15)  # its queryable reachable, "late" never alive
        proxy = genomz.client.ComponentProxy(client, "late", Interface("late"))
        with pytest.raises(NoAnswer, match="no component 'late'"):
            proxy.request(1).wait(timeout=30)
    assert said == ["1"]
