"""Hostile GenoM3 specifications ("bombs"), each written into a folder at test time, with the
part of the one-line error that names the limit it must end on. Used by the tests of
``genomz gen``'s bounds and by benchmarks/doors/gen.py."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from genomz.gen import limits as L

ROOT = Path(__file__).resolve().parents[3]
MB = 1 << 20
MEMORY_CAP_BYTES = 2 << 30
"""The address space a bombed ``genomz gen`` gets: what today's unbounded reading would take
dies there (a traceback) instead of taking the machine."""
SECRET = "root:$6$Zq8SECRETHASHxyz:19000:0:99999:7:::"
"""The content of the stand-in for /etc/shadow: no error may quote it."""


@dataclass(frozen=True)
class Bomb:
    name: str
    write: Callable[[Path], Path]
    """Writes the bomb's files into a folder; returns the specification to read."""
    error: str
    """What the error line must say (the limit, or why it is refused)."""
    at: str = "bomb.gen:1:1: "
    """Where the error points (``FILE:LINE:COL: ``; the file alone for the file itself)."""
    status: int = 2


@dataclass(frozen=True)
class Run:
    status: int | None
    """The exit status; None when it had to be killed at the timeout."""
    out: str
    err: str
    seconds: float
    peak_rss_mb: float


def run_gen(spec: Path, timeout_s: float = 120.0) -> Run:
    """``genomz gen SPEC`` in its own process, its address space capped: its status, output,
    time and peak resident memory (its own ``ru_maxrss``, through ``wait4``)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start_s = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "gen", str(spec)], cwd=ROOT,
                                stdin=subprocess.DEVNULL, stdout=out, stderr=err, preexec_fn=_cap_memory)
        status, usage = _wait(proc, start_s + timeout_s)
        seconds = time.monotonic() - start_s
        out.seek(0)
        err.seek(0)
        return Run(status, out.read().decode(errors="replace"), err.read().decode(errors="replace"),
                   seconds, usage.ru_maxrss / 1024)


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


def _wait(proc: subprocess.Popen, deadline_s: float) -> tuple[int | None, resource.struct_rusage]:
    """Reap ``proc`` (killed at ``deadline_s``): its exit status (None if killed) and usage."""
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return proc.returncode, usage
        if time.monotonic() > deadline_s:
            proc.send_signal(signal.SIGKILL)
            _, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
            return None, usage
        time.sleep(0.02)


def spec_of(text: str) -> Callable[[Path], Path]:
    """A bomb that is one specification, ``text``."""
    return lambda folder: _spec(folder, text)


def _spec(folder: Path, text: str, name: str = "bomb.gen") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def include_fifo(folder: Path) -> Path:
    os.mkfifo(folder / "pipe.idl")
    return _spec(folder, '#include "pipe.idl"\n')


def include_directory(folder: Path) -> Path:
    (folder / "dir.idl").mkdir()
    return _spec(folder, '#include "dir.idl"\n')


def include_secret(folder: Path) -> Path:
    """An include of a file that is no GenoM3 file (a stand-in for /etc/shadow)."""
    (folder / "shadow").write_text(SECRET + "\n")
    return _spec(folder, '#include "shadow"\ncomponent c {};\n')


def include_link_to_secret(folder: Path) -> Path:
    """An include of a GenoM3 name that links to a file that is not one."""
    (folder / "shadow").write_text(SECRET + "\n")
    (folder / "pose.idl").symlink_to(folder / "shadow")
    return _spec(folder, '#include "pose.idl"\ncomponent c {};\n')


def define_chain(folder: Path) -> Path:
    """40 lines of macros, each twice the one before: 2^40 tokens."""
    lines = ["#define A0 x"] + [f"#define A{i} A{i - 1} A{i - 1}" for i in range(1, 41)]
    return _spec(folder, "\n".join(lines) + "\nA40\n")


def macro_chain(folder: Path) -> Path:
    """A chain of 2000 macros, each the next: deep, not wide."""
    lines = [f"#define M{i} M{i + 1}" for i in range(2000)]
    return _spec(folder, "\n".join(lines) + "\nM0\n")


def function_macro(folder: Path) -> Path:
    """F(x) is ten x: F(F(F(...(a)))) nine deep is 10^9 tokens."""
    return _spec(folder, "#define F(x) x x x x x x x x x x\nF(F(F(F(F(F(F(F(F(a)))))))))\n")


def structs_100k(folder: Path) -> Path:
    """100 000 structs in one 2.7 MB file."""
    return _spec(folder, "".join(f"struct s{i} {{ long a; }};\n" for i in range(100_000)))


def structs_included(folder: Path) -> Path:
    """100 000 structs from a file of 1 000 included a hundred times (each inclusion small)."""
    (folder / "many.idl").write_text("".join(f"struct s{i} {{ long a; }};\n" for i in range(1000)))
    return _spec(folder, '#include "many.idl"\n' * 100)


def string_10mb(folder: Path) -> Path:
    return _spec(folder, 'const string s = "' + "x" * (10 * MB) + '";\n')


def includes_over_total(folder: Path) -> Path:
    """A 200 kB file (one comment) included eight times: each inclusion counts."""
    (folder / "big.idl").write_text("/*" + "c" * 200_000 + "*/\n")
    return _spec(folder, '#include "big.idl"\n' * 8)


def string_macro_text(folder: Path) -> Path:
    """A macro of a 16 000-character string, used 200 times: 3 MB of text from 16 kB."""
    return _spec(folder, '#define S "' + "x" * 16_000 + '"\n' + "S " * 200 + "\n")


def string_times(folder: Path) -> Path:
    """A string constant multiplied: 4 GB unless strings take no arithmetic."""
    return _spec(folder, 'const string s = "ab" * 2000000000;\ncomponent c { ids { string<s> x; }; };\n')


def string_200kb(folder: Path) -> Path:
    """A string literal in a file of an acceptable size."""
    return _spec(folder, 'const string s = "' + "x" * 200_000 + '";\n')


def comment_50mb(folder: Path) -> Path:
    path = folder / "bomb.gen"
    with path.open("w") as f:
        f.write("/*")
        chunk = "c" * MB
        for _ in range(50):
            f.write(chunk)
        f.write("*/\n")
    return path


def squaring_constants(folder: Path) -> Path:
    """Each constant the square of the one before: 2^(2^40) unless every value is bounded."""
    lines = ["const unsigned long long a0 = 3;"] + [f"const unsigned long long a{i} = a{i - 1} * a{i - 1};"
                                                    for i in range(1, 41)]
    return _spec(folder, "\n".join(lines) + "\n")


def fanout_constants(folder: Path) -> Path:
    """Each constant names the one before four times: 4^40 evaluations unless each is once."""
    lines = ["const long b0 = 1;"] + [f"const long b{i} = b{i - 1} - b{i - 1} + b{i - 1} - b{i - 1};"
                                      for i in range(1, 41)]
    return _spec(folder, "\n".join(lines) + "\ncomponent c { ids { long x[b40 + 1]; }; };\n")


def deep_nesting(folder: Path) -> Path:
    """10 000 modules, one inside the other."""
    return _spec(folder, "module m {" * 10_000 + "};" * 10_000 + "\n")


def deep_sequence(folder: Path) -> Path:
    return _spec(folder, "typedef " + "sequence<" * 20_000 + "long" + ">" * 20_000 + " t;\n")


def quadratic_line(folder: Path) -> Path:
    """One line of 60 000 macros, each spliced into the line by pcpp (a copy of the line's
    tail each time): seconds of work, up to the token limit (or the deadline)."""
    return _spec(folder, "#define X a b\n" + "X " * 60_000 + "\n")


def long_expression(folder: Path) -> Path:
    return _spec(folder, "const long x = 1" + "+1" * 20_000 + ";\n")


TOO_LARGE = f"larger than {L.MAX_FILE_BYTES} bytes (the limit on one file)"
BOMBS = [
    Bomb("/dev/zero as the spec", lambda folder: Path("/dev/zero"), "not a regular file", at="/dev/zero: "),
    Bomb("include /dev/zero", spec_of('#include "/dev/zero"\n'), "not a GenoM3 file"),
    Bomb("include a FIFO", include_fifo, "not a regular file"),
    Bomb("include a directory", include_directory, "not a regular file"),
    Bomb("include a secret", include_secret, "not a GenoM3 file"),
    Bomb("include /etc/shadow", spec_of('#include "/etc/shadow"\ncomponent c {};\n'), "not a GenoM3 file"),
    Bomb("include a link to a secret", include_link_to_secret, "not a GenoM3 file"),
    Bomb("include loop", spec_of('#include "bomb.gen"\n'), f"more than {L.MAX_INCLUDE_DEPTH} files (the limit)"),
    Bomb("#define chain", define_chain, f"more than {L.MAX_TOKENS} tokens (the limit", at="bomb.gen:42:1: "),
    Bomb("macro chain 2000 deep", macro_chain, f"macros nested deeper than {L.MAX_MACRO_DEPTH} (the limit",
         at="bomb.gen:2001:1: "),
    Bomb("F(x) bomb", function_macro, f"more than {L.MAX_TOKENS} tokens (the limit", at="bomb.gen:2:1: "),
    Bomb("quadratic macro line", quadratic_line, f"more than {L.MAX_TOKENS} tokens (the limit", at="bomb.gen:2:1: "),
    Bomb("100k structs", structs_100k, TOO_LARGE, at="bomb.gen: "),
    Bomb("100k structs included", structs_included, f"more than {L.MAX_DECLARATIONS} declarations (the limit)",
         at="many.idl:1:1: "),
    Bomb("includes over 1 MiB in all", includes_over_total,
         f"the files read exceed {L.MAX_TOTAL_BYTES} bytes in all (the limit)", at="bomb.gen:6:1: "),
    Bomb("3 MB of text from a macro", string_macro_text,
         f"the preprocessed text exceeds {L.MAX_TEXT_CHARS} characters (the limit)", at="bomb.gen:2:"),
    Bomb("1000-character name", spec_of("const long " + "n" * 1000 + " = 1;\n"),
         f"name of 1000 characters: longer than {L.MAX_NAME_CHARS} (the limit)"),
    Bomb("10 MB string", string_10mb, TOO_LARGE, at="bomb.gen: "),
    Bomb("200 kB string", string_200kb, f"longer than {L.MAX_STRING_CHARS} (the limit)"),
    Bomb("50 MB comment", comment_50mb, TOO_LARGE, at="bomb.gen: "),
    Bomb("100k-digit constant", spec_of("const long long x = " + "1" * 100_000 + ";\n"),
         f"longer than {L.MAX_NUMBER_CHARS} (the limit)"),
    Bomb("1/0", spec_of("const long x = 1/0;\n"), "(integer division or modulo by zero) in 1/0",
         at="bomb.gen:1:12: ", status=1),
    Bomb("1<<100000", spec_of("const long long x = 1<<100000;\n"), "(shift by 100000, not 0 to 64) in 1<<100000",
         at="bomb.gen:1:17: ", status=1),
    Bomb("1e999999", spec_of("const double x = 1e999999;\n"), "1e999999 out of the range of a double",
         at="bomb.gen:1:18: "),
    Bomb("squaring constants", squaring_constants, "out of the range of integers, -2^63 to 2^64-1) in a5*a5",
         at="bomb.gen:7:26: ", status=1),
    Bomb("fan-out constants", fanout_constants, "", at="", status=0),
    Bomb("string times 2e9", string_times, "(arithmetic on a value that is not a number)", at="bomb.gen:1:14: ",
         status=1),
    Bomb("deep nesting", deep_nesting, f"brackets nested deeper than {L.MAX_NESTING} (the limit)"),
    Bomb("deep sequence", deep_sequence, f"brackets nested deeper than {L.MAX_NESTING} (the limit)"),
    Bomb("20k-operator expression", long_expression,
         f"more than {L.MAX_OPERATORS} operators in one expression (the limit)"),
]
"""Every bomb; "fan-out constants" is accepted (41 constants, each evaluated once)."""
