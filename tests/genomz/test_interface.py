"""The one interface model: a real declaration's ``@interface`` JSON read back whole, and what
is not a genomz interface refused naming the field at fault."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from genomz.interface import MAX_INTERFACE_BYTES, Interface, InterfaceError, PortInfo
from genomz.runtime.loader import load_component
from genomz.transport import alive_key, interface_key, open_session
from tests.support import ROOT, unique_ns


@pytest.fixture(scope="module")
def supervisor() -> dict:
    """The supervisor's interface as it goes over the wire (JSON text, read back)."""
    return json.loads(json.dumps(load_component("components/supervisor.py", ROOT).interface()))


def test_a_declaration_reads_back_entry_for_entry(supervisor):
    i = Interface.from_bytes(json.dumps(supervisor).encode())
    assert (i.name, i.doc, i.version, i.digest) == (supervisor["name"], supervisor["doc"], supervisor["version"],
                                                   supervisor["digest"])
    assert [(p.name, p.direction, p.schema, p.type, p.doc, p.lossy) for p in i.ports] == [
        (p["name"], p["direction"], p["schema"], p["type"], p["doc"], p["lossy"]) for p in supervisor["ports"]]
    assert [(s.name, s.kind, s.inputs, s.outputs, list(s.throws), list(s.interrupts), s.task, s.period_s)
            for s in i.services] == [(s["name"], s["kind"], s["inputs"], s["outputs"], s["throws"], s["interrupts"],
                                      s["task"], s["period_s"]) for s in supervisor["services"]]
    assert [(t.name, t.period_s) for t in i.tasks] == [(t["name"], t["period_s"]) for t in supervisor["tasks"]]
    assert [(x.name, x.detail) for x in i.exceptions] == [(x["name"], x["detail"]) for x in supervisor["exceptions"]]
    assert i.raw == supervisor


def test_the_helpers_find_entries_by_name_and_direction(supervisor):
    i = Interface.from_json(supervisor)
    assert i.port("genom_state").direction == "out" and i.port("nope") is None
    assert i.service("kill").input_names() == [] and i.service("nope") is None
    connect = i.service("connect_port")
    assert connect.input_names() == ["local", "remote"] and connect.required() == {"local", "remote"}
    assert {p.name for p in i.out_ports()} | {p.name for p in i.in_ports()} == {p["name"] for p in supervisor["ports"]}
    assert all(p.direction == "out" for p in i.out_ports()) and all(p.direction == "in" for p in i.in_ports())
    thrown = next(t for s in i.services for t in s.throws)
    assert i.exception(thrown) is not None


def _with(supervisor: dict, path: list, value: object) -> dict:
    """A copy of ``supervisor`` with the entry at ``path`` set to ``value`` (deleted when ``...``)."""
    copy = json.loads(json.dumps(supervisor))
    where = copy
    for key in path[:-1]:
        where = where[key]
    if value is ...:
        del where[path[-1]]
    else:
        where[path[-1]] = value
    return copy


@pytest.mark.parametrize("path,value,why", [
    (["name"], "a/b", r"^name: 'a/b' is not a name$"),
    (["name"], ..., r"^name: missing$"),
    (["ports"], ..., r"^ports: missing$"),
    (["services"], {}, r"^services: not a list"),
    (["ports", 1], "junk", r"^ports\[1\]: not an object"),
    (["ports", 0, "name"], "**", r"^ports\[0\]\.name: '\*\*' is not a name$"),
    (["ports", 0, "direction"], "sideways", r"^ports\[0\]\.direction: 'sideways' is neither"),
    (["ports", 0, "schema"], ..., r"^ports\[0\]\.schema: missing$"),
    (["ports", 0, "schema"], [1], r"^ports\[0\]\.schema: not an object"),
    (["ports", 0, "lossy"], "yes", r"^ports\[0\]\.lossy: not a boolean"),
    (["services", 0, "inputs"], ..., r"^services\[0\]\.inputs: missing$"),
    (["services", 0, "inputs", "properties"], [], r"^services\[0\]\.inputs\.properties: not an object of schemas"),
    (["services", 0, "outputs", "properties"], {"x": 1}, r"^services\[0\]\.outputs\.properties: not an object"),
    (["services", 0, "inputs", "required"], ["ghost"], r"^services\[0\]\.inputs\.required: not a list of its"),
    (["services", 0, "doc"], 7, r"^services\[0\]\.doc: not a string"),
    (["services", 0, "throws"], "x", r"^services\[0\]\.throws: not a list of strings"),
    (["services", 0, "period_s"], float("nan"), r"^services\[0\]\.period_s: not a duration"),
    (["tasks", 0, "period_s"], -1, r"^tasks\[0\]\.period_s: not a duration"),
    (["exceptions", 0, "name"], "", r"^exceptions\[0\]\.name: '' is not an exception name$"),
])
def test_a_malformed_interface_is_refused_naming_the_field(supervisor, path, value, why):
    with pytest.raises(InterfaceError, match=why):
        Interface.from_json(_with(supervisor, path, value))


def test_a_name_declared_twice_is_refused(supervisor):
    twice = _with(supervisor, ["services"], supervisor["services"] + supervisor["services"][:1])
    with pytest.raises(InterfaceError, match=r"^services: '\w+' declared twice$"):
        Interface.from_json(twice)


@pytest.mark.parametrize("data,why", [
    (b" " * (MAX_INTERFACE_BYTES + 1), "over"), (b"{", "not JSON"), (b"[" * 100_000, "not JSON"),
    (b"\xff", "not JSON"), (b"[]", "not an object"),
])
def test_text_that_is_not_an_interface_is_refused(data, why):
    with pytest.raises(InterfaceError, match=why):
        Interface.from_bytes(data)


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
                     max_leaves=20)


@given(st.fixed_dictionaries({"name": st.sampled_from(["c", "a/b", 3]),
                              "ports": st.lists(st.dictionaries(
                                  st.sampled_from(["name", "direction", "schema", "lossy", "doc"]), _JSON)
                                  | _JSON, max_size=3),
                              "services": st.lists(st.dictionaries(
                                  st.sampled_from(["name", "inputs", "outputs", "kind", "throws", "task"]), _JSON)
                                  | _JSON, max_size=3)}))
@settings(max_examples=300, deadline=None)
def test_any_json_is_an_interface_or_refused_with_an_interface_error(raw):
    try:
        i = Interface.from_json(raw)
    except InterfaceError as e:
        assert str(e) and len(str(e)) < 300
        return
    assert all(isinstance(p.schema, dict) and p.direction in ("in", "out") for p in i.ports)
    assert all(isinstance(s.inputs, dict) for s in i.services)


def test_a_verb_whose_component_answers_no_interface_says_which_field_in_one_line():
    ns = unique_ns("iface_bad")
    session = open_session()
    try:
        bad = json.dumps({"name": "fake", "ports": "none", "services": []}).encode()
        queryable = session.declare_queryable(interface_key(ns, "fake"), lambda q: q.reply(q.key_expr, bad))
        token = session.liveliness().declare_token(alive_key(ns, "fake"))
        done = subprocess.run([sys.executable, "-m", "genomz.cli", "doc", "fake", "--ns", ns, "--timeout", "10"],
                              cwd=ROOT, capture_output=True, text=True, timeout=60)
        token.undeclare()
        queryable.undeclare()
    finally:
        session.close()
    assert done.returncode == 1, done.stderr
    assert done.stderr.splitlines() == ["genomz doc: not a genomz interface: ports: not a list: 'none'"]
