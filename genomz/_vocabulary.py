"""The words a component declaration is made of, shared by the model and its load-time checks.

The states every activity knows, the namespaces a codel parameter may name, the error a refused
declaration raises, and how a codel's parameters are read.
"""

from __future__ import annotations

import inspect
from typing import Any, Callable

__all__ = ["ETHER", "START", "STOP", "PAUSE", "NAMESPACES", "DeclarationError", "codel_parameters"]
ETHER = "ether"
START = "start"
STOP = "stop"
PAUSE = "pause::"
NAMESPACES = ("ids", "input", "output", "port", "local", "driver")
"""The namespaces a codel parameter may name; ``clock`` needs no declaration."""


class DeclarationError(ValueError):
    """A declaration is refused at load time; the message names the culprit."""


def codel_parameters(fn: Callable[..., Any]) -> list[str]:
    """The parameter names of a codel function."""
    return list(inspect.signature(fn).parameters)
