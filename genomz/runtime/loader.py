"""Finding a component declaration from a SPEC: a file path or a module name."""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import importlib.util
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from genomz.model import Component, DeclarationError
from genomz.excerpt import excerpt

__all__ = ["load_component", "load_component_within", "probe_components", "describe_load_error", "LoadTimeout",
           "LOAD_TIMEOUT_S"]


def load_component(spec: str, base: Path | None = None) -> Component:
    """Import SPEC (``components/demo.py`` or ``components.demo``) and return its ``component``.

    A relative path is looked up under ``base`` first, then the current folder. The module
    must define a module-level ``component``; the declaration is checked before it is returned.
    """
    module = _import(spec, base)
    comp = getattr(module, "component", None)
    if not isinstance(comp, Component):
        raise DeclarationError(f"{spec}: defines no 'component' (a genomz.model.Component)")
    return comp.check()


def _import(spec: str, base: Path | None):
    if spec.endswith(".py") or "/" in spec:
        candidates = [Path(spec)] if Path(spec).is_absolute() else \
            [p for p in ((base / spec) if base else None, Path.cwd() / spec) if p is not None]
        for path in candidates:
            if path.is_file():
                return _import_file(path)
        dotted = spec.removesuffix(".py").replace("/", ".")
        if importlib.util.find_spec(dotted.split(".")[0]) is None:
            raise DeclarationError(f"{spec}: no such file, and no module {dotted}")
        spec = dotted  # components/demo.py names the installed components.demo too
    try:
        return importlib.import_module(spec)
    except ModuleNotFoundError as e:
        raise DeclarationError(f"{spec}: no such module ({e})") from e


def _import_file(path: Path):
    """Import a file as a module; a file inside an installed package imports as that package's.
    A spec in a ``components/`` folder puts its project, the folder above, first on ``sys.path``:
    its ``import codels.<name>.codels`` finds the project's codels (docs/architecture.md, Add a
    component)."""
    if path.resolve().parent.name == "components":
        _first_on_path(path.resolve().parent.parent)
    dotted = _dotted_name(path.resolve())
    if dotted:
        try:
            return importlib.import_module(dotted)
        except ModuleNotFoundError:
            pass
    name = f"genomz_spec_{path.stem}"
    loader_spec = importlib.util.spec_from_file_location(name, path)
    if loader_spec is None or loader_spec.loader is None:
        raise DeclarationError(f"{path}: cannot be imported")
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module
    loader_spec.loader.exec_module(module)
    return module


def _first_on_path(folder: Path) -> None:
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))


def _dotted_name(path: Path) -> str | None:
    """``components.demo`` for ``.../components/demo.py`` when ``components`` is a package."""
    parts = [path.stem]
    folder = path.parent
    while (folder / "__init__.py").is_file():
        parts.insert(0, folder.name)
        folder = folder.parent
    return ".".join(parts) if len(parts) > 1 else None


LOAD_TIMEOUT_S = 30.0
"""How long loading a deployment's component specs may take, all together, before it is refused."""


def probe_components(specs: list[str], base: Path, timeout_s: float = LOAD_TIMEOUT_S) -> dict[str, str]:
    """Load ``specs`` in a child process, bounded by ``timeout_s``: ``{spec: why it cannot be
    loaded}`` for the first that fails (nothing when all load).

    A spec is code: at import it may call ``sys.exit``, ``os._exit``, raise ``KeyboardInterrupt``
    or never return. In a child, none of that can end or freeze the caller; the child is killed
    (with whatever it started) once the time is up. The child sees the caller's ``sys.path`` and
    working folder, so it finds the same modules."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p or os.getcwd() for p in sys.path))
    child = subprocess.Popen([sys.executable, "-m", "genomz.runtime.loader", str(base), *specs],
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                             env=env, start_new_session=True, preexec_fn=_killed_with_parent)
    timed_out = False
    try:
        out, _ = child.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
    finally:
        _kill_group(child)
    if timed_out:
        out, _ = child.communicate()
    return _refusal(specs, _reports(out), child.returncode, timed_out, timeout_s)


class LoadTimeout(Exception):
    """A spec's import did not return within its bound."""


def load_component_within(spec: str, base: Path, timeout_s: float = LOAD_TIMEOUT_S) -> Component:
    """:func:`load_component` in this process, waited for at most ``timeout_s``, else
    :class:`LoadTimeout` naming the spec. For a spec :func:`probe_components` loaded in its
    child: code may tell where it runs, and sleep only here; the import left behind goes on in
    a daemon thread, which does not keep the process alive."""
    outcome: dict[str, object] = {}

    def load() -> None:
        try:
            outcome["component"] = load_component(spec, base)
        except BaseException as e:  # the caller re-raises it, as if it had loaded the spec itself
            outcome["error"] = e

    loading = threading.Thread(target=load, name=f"load {excerpt(spec)}", daemon=True)
    loading.start()
    loading.join(timeout_s)
    if loading.is_alive():
        raise LoadTimeout(_hang_text(spec, timeout_s))
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    return outcome["component"]  # type: ignore[return-value]


def _hang_text(spec: str, timeout_s: float) -> str:
    return f"{spec} did not finish loading within {timeout_s:g} s (does it hang at import?)"


def _killed_with_parent() -> None:
    """In the child, before exec: SIGKILL when the caller dies, killed outright while the child
    hangs (Linux ``PR_SET_PDEATHSIG``; elsewhere, nothing)."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)


def _kill_group(child: subprocess.Popen) -> None:
    """SIGKILL the child's session (it and what it started), then reap the child."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(child.pid, signal.SIGKILL)
    child.wait()


def _reports(out: bytes) -> dict[str, dict]:
    """The child's reports by spec: ``{"spec", "error"}`` lines (anything else is ignored)."""
    reports: dict[str, dict] = {}
    for line in out.decode("utf-8", "replace").splitlines():
        with contextlib.suppress(ValueError):
            report = json.loads(line)
            if isinstance(report, dict) and isinstance(report.get("spec"), str):
                reports[report["spec"]] = report
    return reports


def _refusal(specs: list[str], reports: dict[str, dict], code: int | None, timed_out: bool,
             timeout_s: float) -> dict[str, str]:
    for spec in specs:
        report = reports.get(spec)
        if report is None:
            if timed_out:
                return {spec: _hang_text(spec, timeout_s)}
            return {spec: f"{spec} ended the process loading it (exit code {code}) before it was loaded"}
        if report.get("error") is not None:
            return {spec: str(report["error"])}
    return {}


def describe_load_error(spec: str, e: BaseException) -> str:
    """Why ``spec`` could not be loaded, in one line."""
    if isinstance(e, DeclarationError):
        return f"unknown spec: {e}"
    if isinstance(e, SystemExit):
        return f"{spec} called sys.exit({excerpt(e.code)}) while loading"
    detail = excerpt(str(e))
    return f"cannot load {spec}: {type(e).__name__}" + (f": {detail}" if detail else "")


def _probe_main(args: list[str]) -> int:
    """The child of :func:`probe_components`: ``BASE SPEC...``; one JSON line per spec on the
    original stdout, which the specs' own output (sent to /dev/null) cannot reach."""
    reports = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    base, specs = Path(args[0]), args[1:]
    for spec in specs:
        try:
            load_component(spec, base)
            error = None
        except BaseException as e:  # the spec's code ended the load in any way: say how
            error = describe_load_error(spec, e)
        reports.write(json.dumps({"spec": spec, "error": error}) + "\n")
        if error is not None:
            break
    return 0


if __name__ == "__main__":
    sys.exit(_probe_main(sys.argv[1:]))
