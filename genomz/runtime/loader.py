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
from typing import Sequence

from genomz.model import Component, DeclarationError
from genomz.excerpt import excerpt

__all__ = ["load_component", "load_component_within", "spec_file", "probe_components", "describe_load_error", "LoadTimeout",
           "LOAD_TIMEOUT_S"]


Bases = Path | Sequence[Path] | None
"""The folder, or folders in order, a relative spec path is looked up under before the current folder."""


def load_component(spec: str, base: Bases = None) -> Component:
    """Import SPEC (``components/demo.py`` or ``components.demo``) and return its ``component``.

    A relative path is looked up under ``base`` first (a folder, or folders in order), then the
    current folder (:func:`spec_file`); a file inside a package is imported as that package's
    module, with the folder above its outermost package on ``sys.path`` (so that it finds its
    codels beside it: ``components/demo.py`` finds ``codels.demo``). A module name is looked up
    on ``sys.path``, then in the current folder. The module must define a module-level
    ``component``; the declaration is checked before it is returned.
    """
    module = _import(spec, base)
    comp = getattr(module, "component", None)
    if not isinstance(comp, Component):
        raise DeclarationError(f"{spec}: defines no 'component' (a genomz.model.Component)")
    return comp.check()


def spec_file(spec: str, base: Bases = None) -> Path | None:
    """The file a path-like SPEC names: the first that exists of ``base/SPEC`` (each base in
    order) and ``./SPEC``, or SPEC itself when absolute; None for a module name or no file."""
    if not (spec.endswith(".py") or "/" in spec):
        return None
    if Path(spec).is_absolute():
        return Path(spec) if Path(spec).is_file() else None
    bases = [] if base is None else [base] if isinstance(base, Path) else list(base)
    return next((p for p in (*(Path(b) / spec for b in bases), Path.cwd() / spec) if p.is_file()), None)


def _import(spec: str, base: Bases):
    if spec.endswith(".py") or "/" in spec:
        path = spec_file(spec, base)
        if path is not None:
            return _import_file(path)
        dotted = spec.removesuffix(".py").replace("/", ".")
        if _find_module(dotted.split(".")[0]) is None:
            raise DeclarationError(f"{spec}: no such file, and no module {dotted}")
        spec = dotted  # components/demo.py names the installed components.demo too
    _find_module(spec.split(".")[0])
    try:
        return importlib.import_module(spec)
    except ModuleNotFoundError as e:
        raise DeclarationError(f"{spec}: no such module ({e})") from e


def _find_module(top: str):
    """The module spec of package ``top``, looked up on ``sys.path``, then in the current
    folder (put on ``sys.path`` when it is found there)."""
    found = importlib.util.find_spec(top)
    if found is None and ((Path.cwd() / top).is_dir() or (Path.cwd() / f"{top}.py").is_file()):
        _on_path(Path.cwd())
        found = importlib.util.find_spec(top)
    return found


def _on_path(folder: Path) -> None:
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))


def _import_file(path: Path):
    """Import a file as a module; a file inside a package imports as that package's, from the
    folder above its outermost package. A spec in a ``components/`` folder that is no package
    puts its project, the folder above, on ``sys.path`` all the same: its ``import
    codels.<name>.codels`` finds the project's codels (docs/architecture.md, Add a component)."""
    dotted, root = _dotted_name(path.resolve())
    if dotted is None and path.resolve().parent.name == "components":
        _on_path(path.resolve().parent.parent)
    if dotted:
        _on_path(root)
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


def _dotted_name(path: Path) -> tuple[str | None, Path]:
    """``components.demo`` for ``.../components/demo.py`` when ``components`` is a package, and
    the folder above its outermost package."""
    parts = [path.stem]
    folder = path.parent
    while (folder / "__init__.py").is_file():
        parts.insert(0, folder.name)
        folder = folder.parent
    return (".".join(parts) if len(parts) > 1 else None), folder


LOAD_TIMEOUT_S = 30.0
"""How long loading a deployment's component specs may take, all together, before it is refused."""


def probe_components(specs: list[str], base: Bases, timeout_s: float = LOAD_TIMEOUT_S) -> dict[str, str]:
    """Load ``specs`` in a child process, bounded by ``timeout_s``: ``{spec: why it cannot be
    loaded}`` for the first that fails (nothing when all load).

    A spec is code: at import it may call ``sys.exit``, ``os._exit``, raise ``KeyboardInterrupt``
    or never return. In a child, none of that can end or freeze the caller; the child is killed
    (with whatever it started) once the time is up. The child sees the caller's ``sys.path`` and
    working folder, so it finds the same modules."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p or os.getcwd() for p in sys.path))
    child = subprocess.Popen([sys.executable, "-m", "genomz.runtime.loader", _bases_arg(base), *specs],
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


def _bases_arg(base: Bases) -> str:
    """The child's first argument: the bases, separated by ``os.pathsep``."""
    bases = [] if base is None else [base] if isinstance(base, Path) else list(base)
    return os.pathsep.join(str(b) for b in bases)


class LoadTimeout(Exception):
    """A spec's import did not return within its bound."""


def load_component_within(spec: str, base: Bases, timeout_s: float = LOAD_TIMEOUT_S) -> Component:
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
    """The child of :func:`probe_components`: ``BASES SPEC...`` (the bases separated by ``os.pathsep``); one JSON line per spec on the
    original stdout, which the specs' own output (sent to /dev/null) cannot reach."""
    reports = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
    base, specs = [Path(b) for b in args[0].split(os.pathsep) if b], args[1:]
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
