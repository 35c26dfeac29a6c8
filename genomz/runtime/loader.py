"""Finding a component declaration from a SPEC: a file path or a module name."""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from genomz.model import Component, DeclarationError

__all__ = ["load_component"]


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
    """Import a file as a module; a file inside an installed package imports as that package's."""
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


def _dotted_name(path: Path) -> str | None:
    """``components.demo`` for ``.../components/demo.py`` when ``components`` is a package."""
    parts = [path.stem]
    folder = path.parent
    while (folder / "__init__.py").is_file():
        parts.insert(0, folder.name)
        folder = folder.parent
    return ".".join(parts) if len(parts) > 1 else None
