"""The PyBullet client the twin talks through."""

from __future__ import annotations

from typing import Any

from pybullet_utils.bullet_client import BulletClient

__all__ = ["BoundClient"]


class BoundClient(BulletClient):
    """A :class:`BulletClient` that binds each PyBullet function to its physics client once.

    ``BulletClient`` looks the function up, checks it with ``inspect`` and wraps it in a new
    ``functools.partial`` on every call: about 1.5 µs, some twenty times a twin tick. Here the
    bound function is kept on the instance, where the next lookup finds it directly."""

    def __getattr__(self, name: str) -> Any:
        attribute = super().__getattr__(name)
        if name != "disconnect":  # disconnect marks the client gone: let it run the base's way
            self.__dict__[name] = attribute
        return attribute
