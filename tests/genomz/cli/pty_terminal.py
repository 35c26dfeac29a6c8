"""A command run on a real pseudo-terminal, for the tests of what people see on a terminal."""

from __future__ import annotations

import os
import pty
import re
import select
import signal
import time

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]|\x1b[()][A-Z0-9]|\x1b[=>]|[\x08\x07]")
"""Escape sequences (prompt_toolkit draws with them) and backspaces: gone from :meth:`expect`'s text."""


class Terminal:
    """``argv`` on a pseudo-terminal: type into it, wait for what it writes, collect its exit."""

    def __init__(self, argv: list[str], env: dict[str, str], cwd: str):
        self.pid, self.fd = pty.fork()
        if self.pid == 0:  # the child: the command, nothing else
            try:
                os.chdir(cwd)
                os.execve(argv[0], argv, env)
            finally:
                os._exit(127)
        self.text = ""
        """All the output so far, without escape sequences."""
        self._seen = 0
        self.status: int | None = None

    def send(self, keys: str) -> None:
        os.write(self.fd, keys.encode())

    def expect(self, pattern: str, timeout: float = 10.0) -> re.Match:
        """Wait until the output after the last match matches the regular expression ``pattern``."""
        end = time.monotonic() + timeout
        while True:
            m = re.compile(pattern).search(self.text, self._seen)
            if m:
                self._seen = m.end()
                return m
            left = end - time.monotonic()
            if left <= 0 or not self._read(left):
                raise AssertionError(f"no {pattern!r} within {timeout} s in:\n{self.text[self._seen:]}")

    def _read(self, timeout: float) -> bool:
        ready, _, _ = select.select([self.fd], [], [], min(timeout, 0.1))
        if not ready:
            return True
        try:
            data = os.read(self.fd, 65536)
        except OSError:  # the child closed the terminal
            return False
        self.text += ANSI.sub("", data.decode(errors="replace").replace("\r", ""))
        return bool(data)

    def wait(self, timeout: float = 10.0) -> int:
        """The exit code once the command ended (reading its output meanwhile)."""
        end = time.monotonic() + timeout
        while self.status is None and time.monotonic() < end:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.status = os.waitstatus_to_exitcode(status)
            else:
                self._read(0.1)
        if self.status is None:
            raise AssertionError(f"still running after {timeout} s; output:\n{self.text}")
        return self.status

    def close(self) -> None:
        """Kill the command by pid if it still runs, and close the terminal."""
        if self.status is None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
        os.close(self.fd)
