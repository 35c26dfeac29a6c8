"""Interfaces and values as text: type names, usage, help, values."""

from genomz.cli.render import describe_schema, format_value, list_lines, service_doc, service_usage
from genomz.interface import Interface

MOVE = {"name": "Move", "kind": "function", "doc": "", "throws": [], "interrupts": [], "task": None,
            "period_s": None, "outputs": {"properties": {}},
            "inputs": {"properties": {"to": {"type": "number"},
                                      "speed": {"type": "number", "default": 0.1, "description": "m/s"},
                                      "label": {"type": "string", "default": ""}},
                       "required": ["to"]}}
OPTIONAL = Interface.from_json({"name": "c", "ports": [], "services": [MOVE]}).services[0]


def test_values_print_readably():
    value = {"position": -2.0, "q": [0.0, 1.5], "pose": {"x": 1, "ok": True}, "tasks": [{"name": "motion"}]}
    assert format_value(value) == ["position: -2.0", "q: [0.0, 1.5]", "pose:", "  x: 1", "  ok: true",
                                   "tasks:", "  - name: motion"]


def test_types_read_from_json_schema_as_the_runtime_names_them():
    from genomz.types import Array, Bool, Enum, Float, Int, Optional, Str, Struct

    for t in (Float(), Int(), Bool(), Str(), Enum("up", "down"), Array(Float(), size=6), Array(Int()),
              Optional(Float()), Struct(x=Float(), q=Array(Float(), size=2), mode=Enum("a", "b"))):
        assert describe_schema(t.schema()) == t.describe()


def test_optional_inputs_show_their_default():
    iface = Interface.from_json({"name": "c", "ports": [], "services": [MOVE]})
    assert service_usage("c", OPTIONAL) == "c.Move to=<float> [speed=<float>] [label=<str>]"
    assert "  speed: float = 0.1  m/s" in service_doc(iface, OPTIONAL)


def test_list_lines_align_services_and_ports_in_columns():
    iface = Interface.from_json({"name": "c", "doc": "a thing", "services": [MOVE, {**MOVE, "name": "Stop", "inputs": {}}],
                                 "ports": [{"name": "Pose", "direction": "out", "type": "{x: float}", "schema": {}}]})
    assert list_lines(iface) == [
        "c  a thing",
        "  services:",
        "    Move  function  to: float, speed: float = 0.1, label: str = \"\"",
        "    Stop  function",
        "  ports:",
        "    Pose  out  {x: float}",
    ]
