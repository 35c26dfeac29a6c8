"""genomz: GenoM-style components over Eclipse Zenoh.

Declare a component with :mod:`genomz.model`, host it with ``genomz run SPEC`` (or
:class:`genomz.runtime.host.ComponentHost`), and drive it with :func:`genomz.connect`.
"""

from genomz.client import (
    BadInput, Client, ComponentProxy, Interrupted, NoAnswer, PortReader, RemoteError, Request,
    Sample, connect,
)
from genomz.model import Throw

__all__ = [
    "connect", "Client", "ComponentProxy", "Request", "PortReader", "Sample", "RemoteError",
    "Interrupted", "BadInput", "NoAnswer", "Throw",
]
__version__ = "0.1.0"
