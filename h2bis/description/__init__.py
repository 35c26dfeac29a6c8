"""The robot description: ``h2bis.urdf``, the one model file the control laws and the twin read."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["urdf_path"]


def urdf_path() -> Path:
    """Path of ``h2bis.urdf``."""
    return Path(str(importlib.resources.files(__name__) / "h2bis.urdf"))
