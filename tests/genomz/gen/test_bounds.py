"""The bounds of ``genomz gen`` (genomz.gen.limits): each hostile specification of gen_bombs.py
ends on one clear line naming its limit and where, status 2 (1 for a constant C has no value
for), in its own process within a generous time and under PEAK_RSS_MB; what is just under a
limit is read; a UTF-8 BOM is read; the real GenoM3 material stays far below every limit."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from genomz.cli import main
from genomz.gen import GenError, limits, load
from genomz.gen.limits import Deadline
from genomz.gen.parse import parse
from genomz.gen.preprocess import preprocess
from tests.genomz.gen.gen_bombs import BOMBS, SECRET, run_gen
from tests.genomz.gen.gen_material import GENOM3, needs_material

PEAK_RSS_MB = 500
"""What a bombed ``genomz gen`` may hold at its peak (a real specification: about 45 MB)."""
TIME_BOUND_S = 90.0
"""How long a bomb may take in all, process start included: far over what a loaded machine
needs (a few seconds), far under what today's unbounded reading took (minutes, or forever)."""


@pytest.mark.parametrize("bomb", BOMBS, ids=lambda b: b.name)
def test_bomb_ends_on_its_limit_fast_and_in_bounded_memory(tmp_path, bomb):
    if bomb.name == "include /etc/shadow" and not Path("/etc/shadow").exists():
        pytest.skip("no /etc/shadow here")
    run = run_gen(bomb.write(tmp_path), timeout_s=TIME_BOUND_S)
    assert run.status == bomb.status, (run.status, run.err[-400:])
    assert "Traceback" not in run.err and SECRET not in run.out + run.err
    if bomb.status:
        assert run.err.count("\n") == 1, run.err[-400:]
        assert run.err.startswith("genomz gen: ") and bomb.at in run.err and bomb.error in run.err, run.err
    assert run.peak_rss_mb < PEAK_RSS_MB


def gen(tmp_path: Path, text: str, *options: str, capsys) -> tuple[int, str]:
    path = tmp_path / "c.gen"
    path.write_text(text)
    status = main(["gen", str(path), *options])
    return status, capsys.readouterr().err


def nested_structs(depth: int) -> str:
    """A component whose ids nest ``depth`` brackets deep (its own two, then structs)."""
    structs = depth - 2
    return ("component c { ids { " + "".join(f"struct s{i} {{ " for i in range(structs)) + "long x;"
            + "".join(f" }} m{i};" for i in reversed(range(structs))) + " }; };\n")


def test_nesting_up_to_its_limit_is_read_and_one_more_is_refused(tmp_path, capsys):
    assert gen(tmp_path, nested_structs(limits.MAX_NESTING), "--json", capsys=capsys)[0] == 0
    status, err = gen(tmp_path, nested_structs(limits.MAX_NESTING + 1), capsys=capsys)
    assert status == 2 and f"c.gen:1:1: brackets nested deeper than {limits.MAX_NESTING} (the limit)" in err


def test_operators_up_to_their_limit_are_read_and_one_more_is_refused(tmp_path, capsys):
    def expression(operators: int) -> str:
        return "const long n = 1" + "+1" * operators + ";\ncomponent c { ids { long a[n]; }; };\n"

    assert gen(tmp_path, expression(limits.MAX_OPERATORS), capsys=capsys)[0] == 0
    status, err = gen(tmp_path, expression(limits.MAX_OPERATORS + 1), capsys=capsys)
    assert status == 2 and f"more than {limits.MAX_OPERATORS} operators in one expression" in err


def test_constants_defined_through_constants_are_bounded(tmp_path, capsys):
    def chain(length: int) -> str:
        lines = [f"const long a{i} = a{i + 1} + 1;" for i in range(length - 1)] + [f"const long a{length - 1} = 1;"]
        return "\n".join(lines) + "\ncomponent c { ids { long x[a0]; }; };\n"

    assert gen(tmp_path, chain(limits.MAX_NESTING), capsys=capsys)[0] == 0
    status, err = gen(tmp_path, chain(limits.MAX_NESTING + 1), capsys=capsys)
    assert status == 2 and f"c.gen:{limits.MAX_NESTING + 1}:12: constant a{limits.MAX_NESTING} is defined " \
        f"through more than {limits.MAX_NESTING} other constants (the limit)" in err


def test_a_constant_defined_through_itself_is_named(tmp_path, capsys):
    status, err = gen(tmp_path, "const long a = b;\nconst long b = a;\n", capsys=capsys)
    assert status == 1 and "c.gen:1:12: constant a is defined through itself" in err


def test_a_slow_specification_ends_at_the_deadline(tmp_path, capsys, monkeypatch):
    """One line of 40 000 macros, each spliced into the line: pcpp's splicing makes it seconds."""
    monkeypatch.setattr(limits, "MAX_RUN_S", 0.05)
    status, err = gen(tmp_path, "#define X a b\n" + "X " * 40_000 + "\n", capsys=capsys)
    assert status == 2 and "c.gen:2:1: reading the specification took longer than 0.05 s (the limit)" in err


def test_the_parser_checks_the_deadline_too(tmp_path, monkeypatch):
    path = tmp_path / "c.gen"
    path.write_text("".join(f"struct s{i} {{ long a; }};\n" for i in range(500)))
    pre = preprocess(path)
    monkeypatch.setattr(limits, "MAX_RUN_S", 0.0)
    deadline = Deadline()
    time.sleep(0.01)
    with pytest.raises(GenError, match=r"c.gen:\d+:1: reading the specification took longer than 0 s"):
        parse(pre, deadline)


def test_a_utf8_bom_is_ignored_in_the_specification_and_its_includes(tmp_path, capsys):
    (tmp_path / "t.idl").write_bytes("\ufeffstruct s { long a; };\n".encode())
    text = '\ufeff#include "t.idl"\ncomponent c { ids { s x; }; };\n'
    status, err = gen(tmp_path, text, capsys=capsys)
    assert status == 0, err


def test_a_syntax_error_in_a_file_not_named_as_genom3_is_not_quoted(tmp_path, capsys):
    path = tmp_path / "notes.txt"
    path.write_text(SECRET + "\n")
    assert main(["gen", str(path)]) == 2
    err = capsys.readouterr().err
    assert "notes.txt:1:" in err and "syntax error (not quoted" in err and "SECRET" not in err


@needs_material
@pytest.mark.parametrize("path", sorted(GENOM3.rglob("*.gen")), ids=lambda p: str(p.relative_to(GENOM3)))
def test_real_material_is_far_below_every_limit(path):
    try:
        load(path, opaque_missing=True)
    except GenError as e:  # genom3's own refusals are refused for what they are, not for a limit
        assert "(the limit" not in e.message and "not a GenoM3 file" not in e.message, e
