"""genomz declarations for what GenoM3 has and genomz spells otherwise, each built from plain
:class:`genomz.model.Codel` objects: a task's permanent state machine, codels run in sequence,
an activity's validate codel, an attribute reaching into ids members' members. The mapping
(:mod:`genomz.gen.mapping`) and the declarations ``genomz gen --python`` writes both use them.
"""

from __future__ import annotations

import importlib.util
import inspect
import sys
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any, Callable, Iterable, Mapping

from genomz.model import Codel, DeclarationError, Field, Function, Task
from genomz.types import Struct

__all__ = ["fsm_task", "sequence", "validated", "copying_function", "codels_path", "codels_beside"]


def fsm_task(name: str, period_s: float | None, codels: Iterable[Codel], doc: str = "") -> Task:
    """A task whose permanent codels form a state machine (``start`` first, ``ether`` ends):
    as start/stop codels when each just ends, else run by the task's start, cycle (every
    period; ``pause::s`` resumes there) and stop codels."""
    codels = list(codels)
    by_state = {s: k for k in codels for s in k.states}
    if all(k.yields == ("ether",) for k in codels) and set(by_state) <= {"start", "stop"}:
        return Task(name, period_s=period_s, start=_plain(by_state.get("start")),
                    stop=_plain(by_state.get("stop")), doc=doc)
    machine = _Machine(by_state)
    start = _combined(f"{name}_start", machine.run_start, codels)
    cycle = _combined(f"{name}_cycle", machine.run_cycle, codels) if period_s else None
    stop = _combined(f"{name}_stop", machine.run_stop, codels) if "stop" in by_state else None
    return Task(name, period_s=period_s, start=start, cycle=cycle, stop=stop, doc=doc)


def sequence(name: str, codels: Iterable[Codel], locals: Mapping[str, Field] | None = None) -> Codel:
    """Codels run one after the other as one (a function's codels, its validate first).
    ``locals``: a function's local variables (genomz functions have none), fresh at each call."""
    codels = list(codels)
    fresh = Struct(dict(locals)).fresh_default if locals else None

    def run(views: dict) -> Any:
        if fresh is not None:
            views = {**views, "local": SimpleNamespace(**fresh())}
        result = None
        for k in codels:
            result = _call(k.fn, views)
        return result
    combined = _combined(name, run, codels, hidden="local" if locals else None)
    return combined


def validated(validate: Codel, start: Codel) -> Codel:
    """An activity's start codel preceded by its validate codel: a throw refuses the activity."""
    both = sequence(f"{start.name}_validated", [validate, start])
    return Codel(both.fn, states=start.states, yields=start.yields, reads=both.reads, writes=both.writes)


def copying_function(name: str, inputs: Mapping[str, Field], outputs: Mapping[str, Field],
                     paths: Mapping[str, list], validate: Codel | None = None, **common: Any) -> Function:
    """An attribute whose parameters are members of ids members (``in body.mass``): a function
    copying each input into the ids at its path, each output from it, after ``validate``."""
    tops = {n: p[0] for n, p in paths.items()}
    copy = Codel(_copier(inputs, outputs, paths),
                 reads=[f"input.{n}" for n in inputs] + [f"ids.{tops[n]}" for n in outputs],
                 writes=[f"ids.{tops[n]}" for n in inputs] + [f"output.{n}" for n in outputs])
    codel = sequence(f"{name}_copy", [validate, copy] if validate else [copy])
    return Function(name, codel=codel, inputs=inputs, outputs=outputs, **common)


def _copier(inputs: Mapping[str, Field], outputs: Mapping[str, Field], paths: Mapping[str, list]) -> Callable:
    def copy(**views: Any) -> None:
        for n in inputs:
            _set_path(views["ids"], paths[n], getattr(views["input"], n))
        for n in outputs:
            setattr(views["output"], n, _get_path(views["ids"], paths[n]))
    used = {"ids"} | ({"input"} if inputs else set()) | ({"output"} if outputs else set())
    copy.__signature__ = _signature(sorted(used))  # type: ignore[attr-defined]
    return copy


def _get_path(view: Any, path: list) -> Any:
    value = getattr(view, path[0])
    for part in path[1:]:
        value = value[part]
    return value


def _set_path(view: Any, path: list, value: Any) -> None:
    if len(path) == 1:
        setattr(view, path[0], value)
        return
    top = getattr(view, path[0])
    inner = top
    for part in path[1:-1]:
        inner = inner[part]
    inner[path[-1]] = value
    setattr(view, path[0], top)


class _Machine:
    """A permanent state machine: ``s`` runs at once, ``pause::s`` at the next period,
    ``ether`` (or no answer) ends it."""

    def __init__(self, by_state: Mapping[str, Codel]):
        self.by_state = by_state
        self.state: str | None = "start"

    def _run(self, state: str | None, views: dict) -> None:
        while state is not None and state != "ether" and state in self.by_state:
            target = _call(self.by_state[state].fn, views) or "ether"
            if target.startswith("pause::"):
                self.state = target[len("pause::"):]
                return
            state = target
        self.state = None

    def run_start(self, views: dict) -> None:
        self._run("start", views)

    def run_cycle(self, views: dict) -> None:
        if self.state is not None:
            self._run(self.state, views)

    def run_stop(self, views: dict) -> None:
        self._run("stop", views)


def _plain(k: Codel | None) -> Codel | None:
    return None if k is None else Codel(k.fn, reads=k.reads, writes=k.writes)


def _call(fn: Callable[..., Any], views: dict) -> Any:
    """Call a codel with the views its signature names."""
    names = inspect.signature(fn).parameters
    return fn(**{n: v for n, v in views.items() if n in names})


def _signature(names: list[str]) -> inspect.Signature:
    return inspect.Signature([inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY) for n in names])


def _combined(name: str, body: Callable[[dict], Any], codels: list[Codel], hidden: str | None = None) -> Codel:
    """One codel running several: it reads and writes all they do (but the ``hidden``
    namespace, which it provides itself), and its parameters are the namespaces they use."""
    def shown(names: Iterable[str]) -> list[str]:
        return [n for n in dict.fromkeys(names) if hidden is None or not n.startswith(hidden + ".")]
    reads = shown(n for k in codels for n in k.reads)
    writes = shown(n for k in codels for n in k.writes)
    used = {n.split(".", 1)[0] for n in reads + writes}
    used |= {"clock" for k in codels if "clock" in inspect.signature(k.fn).parameters}

    def run(**views: Any) -> Any:
        return body(views)
    run.__name__ = name
    run.__signature__ = _signature(sorted(used))  # type: ignore[attr-defined]
    return Codel(run, reads=reads, writes=writes)


def codels_path(spec: str, name: str) -> Path:
    """Where the codels of component ``name``, declared in ``spec`` (a ``.gen`` or the declaration
    ``genomz gen --python`` wrote), are by the project's rule: ``codels/<name>/codels.py`` in the
    project folder, the one above the spec's own (``components/``)."""
    return Path(spec).resolve().parent.parent / "codels" / name / "codels.py"


def codels_beside(declaration: str, name: str) -> ModuleType:
    """The codels of ``name``, declared in ``declaration``: the file :func:`codels_path` names,
    loaded from there (whatever else ``codels`` names on ``sys.path``); a
    :class:`~genomz.model.DeclarationError` when it is not there."""
    path = codels_path(declaration, name)
    if not path.is_file():
        raise DeclarationError(f"{declaration}: no codels for {name}: {path} is not a file "
                               f"(codels/{name}/codels.py in the project folder, beside the spec's folder)")
    module_name = f"genomz_codels_{name}_{abs(hash(str(path)))}"
    if module_name in sys.modules:
        return sys.modules[module_name]
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules[module_name] = module
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module
