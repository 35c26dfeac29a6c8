"""``genomz new NAME``: a component that runs at once, GenoM's tutorial reduced (docs/architecture.md,
Add a component).

It writes, under the project folder (``--dir``, default the current one), the declaration
``components/NAME.py`` (ids with one field, one out port, one periodic task, one attribute, one
activity, with their docs), its codels ``codels/NAME/`` (plain functions) and a test
``tests/components/test_NAME.py`` that hosts it in its own process, calls a service and reads a
port; then it prints the lines to add to a deployment file. It never writes over a file: a name
that is not an identifier, or whose files exist, is refused (exit 2) and nothing is written.

With ``--json``: ``{"component", "wrote": [paths], "deployment": TOML, "next": [commands]}``.
"""

from __future__ import annotations

import argparse
import keyword
import re
from pathlib import Path
from string import Template

from genomz.cli.console import EXIT_OK, EXIT_USAGE, Console

__all__ = ["add_verbs", "scaffold", "deployment_lines", "ScaffoldError"]

NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
"""A component name ``genomz new`` takes: a Python identifier (its codels are the package
``codels.NAME``) that is also a deployment's process and component name (at most 64)."""

PACKAGES = {"components": "The project's component declarations.",
            "codels": "The project's codels, one package per component."}
"""The project's packages, given an ``__init__.py`` when the scaffold creates their folder."""

DECLARATION = Template('''\
"""The $name component: a point moving on a line, one step per period (written by genomz new).

Read it top to bottom like a GenoM .gen file: its internal data (ids), the port it publishes,
its exec task, the exceptions its services throw and its services. Its codels, plain functions,
are in codels/$name/codels.py. Host it with `genomz run components/$name.py`; genomz's
docs/architecture.md (Add a component) says the rest.
"""

from codels.$name import codels as c
from genomz.model import Activity, Attribute, Codel, Component, ExceptionDecl, Field, Port, Task

component = Component(
    name="$name",
    doc="A point moving on a line, one step per period (GenoM's tutorial, reduced).",
    ids={"position": Field(float, 0.0, "where the point is, m")},
    ports=[Port.out("state", {"position": Field(float, doc="m")}, doc="where the point is, written at each step")],
    tasks=[Task("motion", period_s=c.PERIOD_S,
                start=Codel(c.publish_state, reads=["ids.position"], writes=["port.state"]),
                doc="moves the point one step per period")],
    exceptions=[ExceptionDecl("out_of_range", doc="positions are limited to [-10, 10] m", position=float)],
    services=[
        Attribute("GetPosition", gets=["position"], doc="Where the point is, m."),
        Activity("GotoPosition", task="motion", doc="Move the point to a position, one step per period.",
                 inputs={"position": Field(float, doc="goal, m")},
                 outputs={"position": Field(float, doc="position reached, m")},
                 codels=[
                     Codel(c.goto_start, yields=["main"], reads=["input.position"]),
                     Codel(c.goto_step, states=["main"], yields=["pause::main", "ether"],
                           reads=["input.position", "ids.position"],
                           writes=["ids.position", "port.state", "output.position"]),
                     Codel(c.goto_stop, states=["stop"], yields=["ether"], reads=["ids.position"],
                           writes=["port.state"]),
                 ],
                 throws=["out_of_range"], interrupts=["GotoPosition"]),
    ],
).check()
''')

CODELS_INIT = Template('''\
"""Codels of the $name component (codels.py)."""
''')

CODELS = Template('''\
"""Codels of the $name component: plain functions its host calls.

Each takes the views its ``Codel`` declares (``ids``, ``input``, ``output``, ``port``), reads and
writes only what it declares, and an activity's codel returns the state to go to: ``"main"``
runs it in the same period, ``"pause::main"`` in the next one, ``"ether"`` ends the activity.
Positions in metres.
"""

from __future__ import annotations

from genomz.model import Throw

PERIOD_S = 0.05
"""The motion task's period."""
STEP_M = 0.1
"""How far the point moves in one period."""
MAX_POSITION_M = 10.0


def publish_state(ids, port) -> None:
    """Task start: the state port is readable from launch on."""
    port.state.write({"position": ids.position})


def goto_start(input) -> str:
    """GotoPosition's entry: refuse a goal out of range, else start moving in this period."""
    if abs(input.position) > MAX_POSITION_M:
        raise Throw("out_of_range", position=input.position)
    return "main"


def goto_step(ids, input, port, output) -> str:
    """One step towards the goal; the activity ends on it."""
    error = input.position - ids.position
    if abs(error) <= STEP_M:
        ids.position = output.position = input.position
        port.state.write({"position": ids.position})
        return "ether"
    ids.position = ids.position + (STEP_M if error > 0 else -STEP_M)
    port.state.write({"position": ids.position})
    return "pause::main"


def goto_stop(ids, port) -> str:
    """Where an interrupted GotoPosition goes: the point stays where it is."""
    port.state.write({"position": ids.position})
    return "ether"
''')

TEST = Template('''\
"""The $name component hosted in its own process (`genomz run`), driven through the client: a
service called, its port read (written by genomz new; run it with `python -m pytest`)."""

import os
import signal
import subprocess
import sys
import uuid
from contextlib import suppress
from pathlib import Path

import pytest

import genomz

PROJECT = Path(__file__).resolve().parents[2]
"""The project folder: the one holding components/ and codels/."""
SPEC = "components/$name.py"
START_TIMEOUT_S = 30.0
"""How long the component may take to come up (generous: a loaded machine is slow)."""


def stop(host: subprocess.Popen, client: genomz.Client) -> None:
    """Ask the component to exit (its kill service); SIGINT, then SIGKILL, if it lingers."""
    with suppress(genomz.NoAnswer, genomz.RemoteError):
        client.component("$name", timeout=1.0).kill()
    with suppress(subprocess.TimeoutExpired):
        host.wait(5)
    for sig in (signal.SIGINT, signal.SIGKILL):
        if host.poll() is None:
            host.send_signal(sig)
            with suppress(subprocess.TimeoutExpired):
                host.wait(5)


def come_up(host: subprocess.Popen, client: genomz.Client) -> genomz.ComponentProxy:
    """The component's proxy once it answers; else what its process said."""
    try:
        return client.component("$name", timeout=START_TIMEOUT_S)
    except genomz.NoAnswer:
        stop(host, client)
        pytest.fail(f"{SPEC} did not come up: {host.stdout.read()}")


@pytest.fixture
def proxy():
    """The component hosted in a namespace of its own, and a client's proxy of it."""
    ns = f"test_${name}_{os.getpid()}_{uuid.uuid4().hex[:6]}"
    host = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", SPEC, "--ns", ns], cwd=PROJECT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    client = genomz.connect(ns=ns)
    try:
        yield come_up(host, client)
    finally:
        stop(host, client)
        client.close()
        host.stdout.close()


def test_goto_position_moves_the_point_there_and_its_port_says_so(proxy):
    assert proxy.GotoPosition(position=1.0, timeout=30).wait() == {"position": 1.0}
    assert proxy.port("state").read().value == {"position": 1.0}
    assert proxy.GetPosition() == {"position": 1.0}


def test_a_goal_out_of_range_is_refused(proxy):
    with pytest.raises(genomz.RemoteError) as refused:
        proxy.GotoPosition(position=11.0, timeout=30)
    assert refused.value.name == "$name::out_of_range"
''')

DEPLOYMENT = Template('''\
[[process]]
name = "$name"
components = ["$name"]

[component.$name]
spec = "components/$name.py"
''')


class ScaffoldError(Exception):
    """A name or folder ``genomz new`` refuses; nothing was written."""


def files_of(name: str) -> dict[str, str]:
    """What ``genomz new NAME`` writes, by path relative to the project folder."""
    return {
        f"components/{name}.py": DECLARATION.substitute(name=name),
        f"codels/{name}/__init__.py": CODELS_INIT.substitute(name=name),
        f"codels/{name}/codels.py": CODELS.substitute(name=name),
        f"tests/components/test_{name}.py": TEST.substitute(name=name),
    }


def deployment_lines(name: str) -> str:
    """The lines to add to a deployment file (docs/deployment.md): a process that hosts it, and
    its ``[component.NAME]`` table."""
    return DEPLOYMENT.substitute(name=name)


def check_name(name: str) -> None:
    if not NAME.fullmatch(name) or keyword.iskeyword(name):
        raise ScaffoldError(f"{name!r} is not a component name: an identifier (letters, digits, _, not first "
                            f"a digit, at most 64) that is not a Python keyword")


def _package_inits(project: Path) -> dict[str, str]:
    return {f"{top}/__init__.py": f'"""{doc}"""\n' for top, doc in PACKAGES.items() if not (project / top).exists()}


def scaffold(project: Path, name: str) -> list[Path]:
    """Write the component's files under ``project``; refuse (:class:`ScaffoldError`, nothing
    written) a bad name, a project that is not a folder, or a file or folder already there."""
    check_name(name)
    if not project.is_dir():
        raise ScaffoldError(f"--dir {project}: no such folder")
    files = files_of(name)
    files.update(_package_inits(project))
    taken = [project / p for p in [*files, f"codels/{name}"] if (project / p).exists()]
    if taken:
        raise ScaffoldError(f"{taken[0]} exists: choose another name (nothing was written)")
    return _write_all(project, files)


def _write_all(project: Path, files: dict[str, str]) -> list[Path]:
    """Write every file, each new (``x`` mode); on a failure remove what this call wrote."""
    written: list[Path] = []
    try:
        for relative, text in sorted(files.items()):
            path = project / relative
            path.parent.mkdir(parents=True, exist_ok=True)
            with path.open("x") as f:
                f.write(text)
            written.append(path)
    except OSError as e:
        for path in written:
            path.unlink(missing_ok=True)
        raise ScaffoldError(f"cannot write {e.filename or project}: {e.strerror or e} "
                            f"(what it wrote is removed)") from None
    return written


def next_commands(name: str) -> list[str]:
    """What to type next, from the project folder (docs/architecture.md, Add a component)."""
    return [f"genomz run components/{name}.py", f"genomz call {name}.GotoPosition position=1.0",
            f"genomz echo {name}/state --once", f"python -m pytest tests/components/test_{name}.py"]


def add_verbs(sub: argparse._SubParsersAction) -> None:
    new = sub.add_parser("new", help="write a new component that runs at once: declaration, codels, test")
    new.add_argument("name", metavar="NAME", help="the component's name (an identifier)")
    new.add_argument("--dir", default=".", metavar="DIR", help="the project folder (default: the current one)")
    new.add_argument("--json", action="store_true",
                     help='print {"component", "wrote", "deployment", "next"} as JSON')
    new.set_defaults(func=_new)


def _new(args: argparse.Namespace) -> int:
    console: Console = args.console
    try:
        written = scaffold(Path(args.dir), args.name)
    except ScaffoldError as e:
        console.error("new", str(e))
        return EXIT_USAGE
    if args.json:
        console.print_json({"component": args.name, "wrote": [str(p) for p in written],
                            "deployment": deployment_lines(args.name), "next": next_commands(args.name)})
        return EXIT_OK
    console.print("\n".join(f"wrote {p}" for p in written))
    where = "" if args.dir == "." else f" (in {args.dir})"
    console.print(f"\nthen{where}:\n" + "\n".join(f"  {c}" for c in next_commands(args.name)))
    console.print("\nadd to a deployment file (docs/deployment.md), then `genomz check FILE`:\n")
    console.print(deployment_lines(args.name).rstrip("\n"))
    return EXIT_OK
