"""The ``genomz`` distribution alone: its wheel holds ``genomz`` and nothing else, installing it
pulls exactly eclipse-zenoh and msgpack, and in that environment the checkout's demo component
is hosted and called while the application's libraries are absent and a verb whose extra is
missing says which to install."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
import zipfile
from pathlib import Path

from genomz.procs import stop_processes
from tests.support import ROOT

CORE = {"eclipse-zenoh", "msgpack"}
ABSENT = ("pybullet", "mcap", "matplotlib", "numpy", "pinocchio", "foxglove", "lark")
"""Libraries of the extras, none of which ``pip install genomz`` may bring."""
INSTALL_TIMEOUT_S = 300.0


def build_wheel(tmp: Path) -> Path:
    """The wheel of a copy of the distribution's sources (the checkout's own tree stays clean of
    build output)."""
    src = tmp / "src"
    shutil.copytree(ROOT / "genomz", src / "genomz", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp / "dist")],
                   check=True, capture_output=True, timeout=INSTALL_TIMEOUT_S)
    wheel, = (tmp / "dist").glob("genomz-*.whl")
    return wheel


def requirements(wheel: Path) -> tuple[set[str], set[str]]:
    """The top-level entries of ``wheel``, and its Requires-Dist without an extra (names only)."""
    with zipfile.ZipFile(wheel) as z:
        tops = {n.split("/")[0] for n in z.namelist()}
        meta = z.read(next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))).decode()
    required = {line.split(":", 1)[1].strip() for line in meta.splitlines() if line.startswith("Requires-Dist:")}
    plain = {r.split(">")[0].split("=")[0].split("<")[0].strip() for r in required if "extra ==" not in r}
    return tops, plain


def clean_env() -> dict[str, str]:
    """The environment of a user of that venv: nothing of this checkout on the import path."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "GENOMZ_PROJECT")}


def genomz(venv: Path, *args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(venv / "bin" / "genomz"), *args], cwd=ROOT, env=clean_env(), capture_output=True,
                          text=True, timeout=timeout_s)


def call_until_alive(venv: Path, ns: str, deadline_s: float) -> subprocess.CompletedProcess:
    until = time.monotonic() + deadline_s
    while True:
        out = genomz(venv, "call", "demo.GotoPosition", "position=1.5", "--ns", ns)
        if out.returncode != 3 or time.monotonic() > until:
            return out
        time.sleep(0.5)


def test_the_wheel_alone_hosts_the_checkouts_demo_without_the_applications_libraries(tmp_path):
    wheel = build_wheel(tmp_path)
    tops, plain = requirements(wheel)
    assert tops == {"genomz", wheel.name.split("-py3")[0] + ".dist-info"}, tops
    assert plain == CORE, plain

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=INSTALL_TIMEOUT_S)
    subprocess.run([str(venv / "bin" / "pip"), "install", "-q", str(wheel)], check=True, capture_output=True,
                   env=clean_env(), timeout=INSTALL_TIMEOUT_S)
    listed = subprocess.run([str(venv / "bin" / "pip"), "list", "--format", "json"], check=True, env=clean_env(),
                            capture_output=True, text=True, timeout=60)
    installed = {p["name"].lower() for p in json.loads(listed.stdout)} - {"pip", "setuptools"}
    assert installed == CORE | {"genomz"}, installed
    for library in ABSENT:
        probe = subprocess.run([str(venv / "bin" / "python"), "-c", f"import {library}"], cwd=ROOT, env=clean_env(),
                               capture_output=True, text=True, timeout=60)
        assert probe.returncode == 1 and "ModuleNotFoundError" in probe.stderr, (library, probe.stderr)

    ns = f"pkg{uuid.uuid4().hex[:8]}"
    host = subprocess.Popen([str(venv / "bin" / "genomz"), "run", "components/demo.py", "--ns", ns], cwd=ROOT,
                            env=clean_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        called = call_until_alive(venv, ns, deadline_s=60.0)
        # The answer, not the exit code: on a loaded machine zenoh may time out closing the
        # caller's session after the call (a traceback after the answer, exit 1).
        assert called.stdout.strip() == "position: 1.5", called.stdout + called.stderr
        genomz(venv, "call", "demo.kill", "--ns", ns)
        assert host.wait(timeout=30) == 0
    finally:
        stop_processes([host], [(signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)])

    record = genomz(venv, "record", "-o", str(tmp_path / "x.mcap"), "--ns", ns)
    assert (record.returncode, record.stdout) == (2, "")
    assert record.stderr == "genomz record: needs the 'record' extra (no module mcap): pip install 'genomz[record]'\n"
    plot = genomz(venv, "plot", str(tmp_path / "x.mcap"), "--fields", "demo/Mobile.position", "-o", "f.png")
    assert plot.returncode == 2 and plot.stderr.startswith("genomz plot: needs the 'plot' extra"), plot.stderr


WITHOUT = "import sys; sys.modules.update(dict.fromkeys(sys.argv[1].split(','))); from genomz.cli import main; sys.exit(main(sys.argv[2:]))"
"""``genomz`` run with the libraries named in its first argument made unimportable."""


def test_a_verb_whose_extra_is_missing_says_which_to_install_in_one_line(tmp_path):
    for missing, verb, extra in [("mcap", ["record", "-o", str(tmp_path / "x.mcap")], "record"),
                                 ("mcap,matplotlib", ["plot", "x.mcap", "--fields", "a/b", "-o", "f.png"], "plot"),
                                 ("lark", ["gen", "components/demo.gen"], "gen"),
                                 ("foxglove", ["foxglove", "--ns", "nobody"], "foxglove")]:
        out = subprocess.run([sys.executable, "-c", WITHOUT, missing, *verb], cwd=ROOT, capture_output=True,
                             text=True, timeout=60)
        module = missing.split(",")[0]
        assert (out.returncode, out.stdout) == (2, ""), out.stderr
        assert out.stderr == (f"genomz {verb[0]}: needs the {extra!r} extra (no module {module}): "
                              f"pip install 'genomz[{extra}]'\n")
