"""Every key of a deployment file given a value of any shape: a Deployment or a DeploymentError
in one line, never another exception (hypothesis)."""

import copy
import datetime
import json

import pytest

from genomz.deploy import model
from genomz.deploy.model import Deployment, DeploymentError
from genomz.deploy.reader import NAME, Reader
from tests.support import ROOT

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings, strategies as st  # noqa: E402

BASE = {
    "namespace": "fuzz",
    "max_payload_bytes": 4096,
    "clock": {"mode": "realtime", "priority": 10, "cpu_latency_us": 0},
    "zenoh": {"router": True, "component_user": "robot", "listen": ["tcp/127.0.0.1:0"], "connect": [],
              "users": {"robot": "r", "op": "o"}, "acl": {"op": ["read", "call"]}, "tls": {}},
    "process": [{"name": "p", "components": ["demo"], "restart": "on-failure", "max_restarts": 2,
                 "after": [], "host": "127.0.0.2"},
                {"name": "q", "components": ["locomotion"], "after": ["p"]}],
    "component": {"demo": {"spec": str(ROOT / "components" / "demo.py"), "params": {"speed": 0.5},
                           "connections": {}, "drivers": {}, "max_payload_bytes": 1024},
                  "locomotion": {"spec": str(ROOT / "components" / "locomotion.py")}},
    "connect": {},
    "mission": {"call": "demo.GotoPosition", "args": {"position": 0.1}, "timeout_s": 10,
                "progress": {"port": "demo/Mobile", "fields": ["position"]}},
    "record": {"enabled": True, "path": "s.mcap", "topics": ["fuzz/**"], "mode": "taps"},
    "cpus": {"2": {"p": [1], "launcher": [0]}},
}
"""A valid deployment using every key (but ``report``, whose module would be imported, and the
specs, whose loading has tests of its own)."""


def key_paths(node, path=()):
    """Every key path of BASE, lists by index, the component's spec left out."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        if k != "spec":
            yield path + (k,)
            yield from key_paths(v, path + (k,))


PATHS = sorted(set(key_paths(BASE)), key=str)

scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(-3, 3),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(["demo", "p", "read", "taps", "../x", "a/b", "x\ny", "robot", "tcp/127.0.0.1:0",
                                     "demo.GotoPosition", "demo/Mobile", "127.0.0.1", "on-failure", "lockstep"]),
                    st.dates(), st.times())
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=8)


def with_value(raw: dict, path: tuple, value) -> None:
    node = raw
    for k in path[:-1]:
        node = node[k] if isinstance(node, dict) and k in node or isinstance(node, list) and isinstance(k, int) \
            and k < len(node) else None
        if not isinstance(node, (dict, list)):
            return
    last = path[-1]
    if value is None and isinstance(node, dict):
        node.pop(last, None)
    elif isinstance(node, dict) or isinstance(last, int) and last < len(node):
        node[last] = value


def validate(raw: dict, tmp_file) -> Deployment:
    text = "# fuzzed\n"
    return model._validate(raw, Reader(tmp_file, text), tmp_file, text)


def test_the_base_deployment_is_valid(tmp_path):
    assert validate(copy.deepcopy(BASE), tmp_path / "d.toml").components["demo"].max_payload_bytes == 1024


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(changes=st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=3))
def test_any_value_at_any_key_is_a_deployment_or_one_located_error(changes, tmp_path):
    raw = copy.deepcopy(BASE)
    for path, value in changes:
        with_value(raw, path, value)
    try:
        d = validate(raw, tmp_path / "d.toml")
    except DeploymentError as e:
        event(f"refused at {e.key.split('.')[0] or 'the top'}")
        assert str(e).startswith(str(tmp_path / "d.toml")) and "\n" not in str(e) and len(str(e)) < 500, str(e)
        return
    event("accepted")
    for c in d.components.values():  # what the plan files carry
        json.dumps([c.params, c.connections, c.drivers, c.max_payload_bytes])
        assert isinstance(c.max_payload_bytes, int) and c.max_payload_bytes > 0
    for p in d.processes:
        assert NAME.fullmatch(p.name) and all(isinstance(a, str) for a in p.after)
    assert d.record is None or "/" not in d.record.path
    assert d.mission is None or d.mission.timeout_s is None or 0 < d.mission.timeout_s < float("inf")
    assert not any(isinstance(v, (datetime.date, datetime.time)) for v in d.zenoh.users.values())
    d.start_order()
