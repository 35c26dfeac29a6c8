"""Small file systems for disk-error tests: a full disk and a read-only one, for real.

Mounting needs root (as here and in CI); elsewhere :data:`CAN_MOUNT` is False and the tests
that need a real file system skip, those that can inject the error do so instead.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import subprocess
from pathlib import Path
from typing import Iterator

CAN_MOUNT = os.geteuid() == 0 and shutil.which("mount") is not None
FILL_CHUNK_BYTES = 4096


@contextlib.contextmanager
def tmpfs(directory: Path, size: str = "256k", read_only: bool = False) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted on ``directory`` (created), unmounted at the end."""
    directory.mkdir(parents=True, exist_ok=True)
    options = f"size={size}" + (",ro" if read_only else "")
    subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(directory)], check=True)
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], check=False)


def fill(directory: Path, name: str = "filler") -> Path:
    """Write a file into ``directory`` until its file system is full; the file."""
    path = directory / name
    block = os.urandom(FILL_CHUNK_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        while True:
            try:
                os.write(fd, block)
            except OSError as e:
                if e.errno != errno.ENOSPC:
                    raise
                break
        with contextlib.suppress(OSError):  # the last few bytes of a page
            while os.write(fd, b"\0" * 64):
                pass
    finally:
        os.close(fd)
    return path
