"""How a tap or the recorder that stopped on a disk error tells the launcher, wherever it runs.

A full or read-only run folder cannot carry the news (nor the log the process would print it
to): a stopped writer sends one datagram to an abstract Unix socket named after the folder it
writes into (its device and inode), where the launcher of that run folder listens. Nobody
listening (a recording outside a launch) costs one failed ``sendto``.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import sys
import threading
from dataclasses import asdict, dataclass
from typing import Callable

__all__ = ["RecordingStopped", "disk_error_text", "say_once", "send_stop_notice", "StopNoticeListener"]

_NOTICE_MAX_BYTES = 4096
_POLL_S = 0.2


@dataclass(frozen=True)
class RecordingStopped:
    """A writer that stopped on a disk error: its file, why, how long it had recorded, and how
    many messages it dropped since."""

    file: str
    reason: str
    recorded_s: float
    dropped: int = 0

    def line(self, recording: str | None = None) -> str:
        """``recording stopped: no space left on device (session.mcap, 12.3 s recorded)``, of
        this file or of the ``recording`` it was part of."""
        return f"recording stopped: {self.reason} ({recording or self.file}, {self.recorded_s:.1f} s recorded)"

    def to_bytes(self) -> bytes:
        return json.dumps(asdict(self)).encode()

    @classmethod
    def from_bytes(cls, data: bytes) -> "RecordingStopped | None":
        """None for anything that is not a notice (the socket is open to any local process)."""
        try:
            raw = json.loads(data)
            stopped = cls(str(raw["file"])[:200], str(raw["reason"])[:200], float(raw["recorded_s"]),
                          int(raw["dropped"]))
        except (ValueError, TypeError, KeyError, RecursionError):
            return None
        return stopped


def disk_error_text(e: OSError) -> str:
    """``no space left on device``: the error's own words, lower case, without the file."""
    text = os.strerror(e.errno) if e.errno else str(e)
    if e.errno == errno.EDQUOT:
        text = "disk quota exceeded"
    return text[:1].lower() + text[1:]


def say_once(stopped: RecordingStopped) -> None:
    """The line on stderr, which may be a file on the very disk that failed."""
    try:
        print(stopped.line(), file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _address(directory: str | os.PathLike[str]) -> bytes | None:
    try:
        st = os.stat(directory)
    except OSError:
        return None
    return b"\0genomz-recording-stopped-%x-%x" % (st.st_dev, st.st_ino)


def send_stop_notice(directory: str | os.PathLike[str], stopped: RecordingStopped) -> None:
    """Tell the launcher of run folder ``directory``, if there is one."""
    address = _address(directory)
    if address is None:
        return
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.setblocking(False)
            s.sendto(stopped.to_bytes(), address)
    except OSError:
        pass  # nobody listens: not a launched run


class StopNoticeListener:
    """Calls ``on_notice`` (from its own thread) for each notice sent about ``directory``.
    A second listener of the same folder listens to nothing (:attr:`listening` False)."""

    def __init__(self, directory: str | os.PathLike[str], on_notice: Callable[[RecordingStopped], None]):
        self._on_notice = on_notice
        self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
        self._socket.settimeout(_POLL_S)
        self._closed = threading.Event()
        address = _address(directory)
        try:
            if address is None:
                raise OSError(errno.ENOENT, "no folder")
            self._socket.bind(address)
            self.listening = True
        except OSError:
            self.listening = False
        self._thread = threading.Thread(target=self._receive, name="recording-notices", daemon=True)
        if self.listening:
            self._thread.start()

    def close(self) -> None:
        self._closed.set()
        if self.listening:
            self._thread.join()
        self._socket.close()

    def _receive(self) -> None:
        while True:  # after close, until what was sent before is read
            try:
                data = self._socket.recv(_NOTICE_MAX_BYTES)
            except (TimeoutError, socket.timeout):
                if self._closed.is_set():
                    return
                continue
            except OSError:
                return
            stopped = RecordingStopped.from_bytes(data)
            if stopped is not None:
                self._on_notice(stopped)
