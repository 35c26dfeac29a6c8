"""The optional parts of the ``genomz`` distribution: which extra brings which library.

``pip install genomz`` brings what hosting and driving a component needs (eclipse-zenoh,
msgpack); each wing's libraries come with an extra (``pyproject.toml``). The verbs import those
libraries only when they run, and :func:`missing_extra` turns the ``ModuleNotFoundError`` of
one that is not installed into the line that says which extra to install.
"""

from __future__ import annotations

__all__ = ["EXTRA_OF_MODULE", "EXTRA_OF_VERB", "missing_extra"]

EXTRA_OF_MODULE = {
    "mcap": "record",
    "foxglove": "foxglove",
    "websockets": "foxglove",
    "lark": "gen",
    "pcpp": "gen",
    "prompt_toolkit": "shell",
    "argcomplete": "shell",
    "matplotlib": "plot",
    "numpy": "h2bis",
    "pinocchio": "h2bis",
    "pybullet": "h2bis",
    "HersheyFonts": "h2bis",
}
"""The top-level module a library is imported as -> the extra of ``pyproject.toml`` that installs it."""
EXTRA_OF_VERB = {"plot": "plot", "export": "foxglove"}
"""The verbs whose extra brings more than the library found missing first: ``plot`` needs mcap,
then matplotlib (the ``plot`` extra brings both), ``export`` mcap and foxglove-sdk."""


def missing_extra(error: ModuleNotFoundError, verb: str | None = None) -> str | None:
    """``needs the 'record' extra (no module mcap): pip install 'genomz[record]'`` when
    ``error`` is the import of a library an extra brings (the extra of ``verb`` if it has one of
    its own); None for any other module."""
    module = (error.name or "").partition(".")[0]
    extra = EXTRA_OF_MODULE.get(module)
    if extra is None:
        return None
    extra = EXTRA_OF_VERB.get(verb or "", extra)
    return f"needs the {extra!r} extra (no module {module}): pip install 'genomz[{extra}]'"
