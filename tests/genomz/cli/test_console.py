"""Errors as one line and an exit code."""

import genomz
from genomz.cli.console import describe_remote_error, exit_code_for


def test_input_errors_from_the_component_map_to_exit_2_and_throws_to_1():
    assert exit_code_for("genomz::bad_input") == exit_code_for("genomz::unknown_service") == 2
    assert exit_code_for("demo::out_of_range") == exit_code_for("genomz::interrupted") == 1
    e = genomz.RemoteError("genomz::unknown_service", {"service": "Nope", "known": ["A", "B"]})
    assert describe_remote_error("demo.Nope", e) == "demo.Nope: no such service (services: A, B)"
