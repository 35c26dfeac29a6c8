"""Values typed on the command line: call inputs, fields, targets, did-you-mean."""

import pytest

from genomz.cli.console import UsageError
from genomz.cli.values import extract_field, find_port, find_service, inputs_from_args, parse_value, split_target
from genomz.interface import Interface
from tests.genomz.cli.test_render import MOVE, OPTIONAL


def test_values_are_json_when_they_parse_else_text_and_text_for_a_string_input():
    assert [parse_value(t) for t in ("0.5", "-2", "hello", '{"x": 1}')] == [0.5, -2, "hello", {"x": 1}]
    assert parse_value("123", {"type": "string"}) == "123"


def test_optional_inputs_take_their_default_when_not_given():
    assert inputs_from_args(OPTIONAL, ["-1", "label=7"]) == [-1, 0.1, "7"]
    assert inputs_from_args(OPTIONAL, ["to=2"], '{"speed": 0.5}') == [2, 0.5, ""]


def test_a_mistyped_input_or_service_is_told_the_closest_name():
    with pytest.raises(UsageError, match=r"^no input 'sped'; did you mean speed\? \(inputs: to, speed, label\)$"):
        inputs_from_args(OPTIONAL, ["sped=1"])
    ports = [{"name": n, "direction": "out", "schema": {}} for n in ("Pose", "Mobile")]
    iface = Interface.from_json({"name": "c", "services": [MOVE], "ports": ports})
    with pytest.raises(UsageError, match=r"^c has no service 'mo'; did you mean Move\? \(services: Move\)$"):
        find_service(iface, "mo")
    with pytest.raises(UsageError, match=r"^c has no port 'Mobil'; did you mean Mobile\? \(ports: Pose, Mobile\)$"):
        find_port(iface, "Mobil")
    assert find_port(iface, "Pose").name == "Pose"


def test_fields_and_targets_are_read_or_refused_in_one_line():
    assert extract_field({"tasks": [{"name": "motion"}]}, "tasks[0].name") == "motion"
    with pytest.raises(UsageError, match=r"no field 'y' in 'pose.y' \(there: fields x\)"):
        extract_field({"pose": {"x": 1}}, "pose.y")
    assert split_target("demo/Mobile", "/", "PORT") == ("demo", "Mobile")
    with pytest.raises(UsageError, match="expected COMPONENT.SERVICE, got 'demo'"):
        split_target("demo", ".", "SERVICE")
