"""A deployment's project: the folder its specs, codels and the modules it names are imported
from (docs/deployment.md, "The project of a deployment").

The application runs from its checkout, not from site-packages: the project root is the nearest
folder at or above the deployment file's that holds a ``pyproject.toml``, else the current
folder. :func:`use_project` puts it first on this process's import path and on the
``PYTHONPATH`` of the processes it starts (the spec-loading child, the deployment's processes,
the recorder, the Foxglove server), so that all import the same modules; they find it in
``$GENOMZ_PROJECT`` too, for the files of the project their code reads (a mission file).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["PROJECT_MARKER", "PROJECT_ENV", "project_root", "use_project"]

PROJECT_MARKER = "pyproject.toml"
PROJECT_ENV = "GENOMZ_PROJECT"
"""The environment variable that names the project root to the processes a deployment starts."""


def project_root(deployment_file: Path) -> Path:
    """The nearest folder at or above ``deployment_file``'s holding a ``pyproject.toml``; else
    the current folder."""
    folder = deployment_file.resolve().parent
    for candidate in (folder, *folder.parents):
        if (candidate / PROJECT_MARKER).is_file():
            return candidate
    return Path.cwd()


def use_project(root: Path) -> None:
    """``root`` first on ``sys.path`` and on ``$PYTHONPATH`` (once), and in ``$GENOMZ_PROJECT``."""
    path = str(root.resolve())
    os.environ[PROJECT_ENV] = path
    if path not in sys.path:
        sys.path.insert(0, path)
    inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if path not in inherited:
        os.environ["PYTHONPATH"] = os.pathsep.join([path, *inherited])
