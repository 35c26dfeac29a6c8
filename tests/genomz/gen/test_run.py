"""``genomz run FILE.gen --codels PACKAGE``: what refuses to host, in one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from genomz.cli import main
from genomz.gen.compose import codels_beside
from genomz.gen.mapping import component_from_gen
from genomz.model import DeclarationError
from tests.support import ROOT

DEMO_GEN = str(ROOT / "components" / "demo.gen")


def refusal(capsys, *args: str) -> str:
    assert main(["run", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_a_gen_spec_without_codels_package_takes_the_codels_file_of_its_project():
    comp = component_from_gen(DEMO_GEN, None)
    start = comp.task("motion").start.fn
    assert start.__name__ == "publish_initial" and Path(start.__code__.co_filename) == ROOT / "codels" / "demo" / "codels.py"


def test_a_gen_spec_with_neither_codels_package_nor_file_is_refused_in_one_line(tmp_path: Path, capsys):
    spec = tmp_path / "components" / "demo.gen"
    spec.parent.mkdir()
    spec.write_text(Path(DEMO_GEN).read_text())
    err = refusal(capsys, str(spec))
    assert f"no codels for demo: {tmp_path / 'codels' / 'demo' / 'codels.py'} is not a file" in err
    assert "or give --codels PACKAGE" in err


def test_a_declaration_s_codels_are_never_looked_for_as_a_codels_module(tmp_path: Path):
    """``codels.demo.codels`` is importable here: a declaration elsewhere still does not get it."""
    with pytest.raises(DeclarationError, match="no codels for demo: .* is not a file"):
        codels_beside(str(tmp_path / "components" / "demo.py"), "demo")


def test_a_package_lacking_codels_is_named_with_them(capsys):
    err = refusal(capsys, DEMO_GEN, "--codels", "codels.locomotion")
    assert "--codels codels.locomotion: no codel check_speed, goto_start" in err


def test_an_unknown_package(capsys):
    assert "--codels no_such_codels: no such package" in refusal(capsys, DEMO_GEN, "--codels", "no_such_codels")


def test_a_refused_spec_says_where(tmp_path: Path, capsys):
    spec = tmp_path / "bad.gen"
    spec.write_text("component c {\n  function f() { interrupt nothing; };\n};\n")
    assert f"{spec}:2:18: unknown service nothing" in refusal(capsys, str(spec), "--codels", "codels.demo")


def test_codels_found_in_the_package_modules():
    comp = component_from_gen(DEMO_GEN, "codels.demo")
    from codels.demo import codels
    assert comp.task("motion").start.fn is codels.publish_initial
    assert [k.fn for k in comp.service("GotoPosition").codels()][:2] == [codels.goto_start, codels.move_step]


@pytest.mark.parametrize("option", [["-D", "X=1"], ["-I", "/nonexistent"], ["--opaque-missing"]])
def test_run_takes_the_preprocessing_options(option, capsys):
    err = refusal(capsys, DEMO_GEN, "--codels", "no_such_codels", *option)
    assert "no such package" in err  # the options parsed, the spec read, its codels looked for
