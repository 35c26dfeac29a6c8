"""Writing the verbs' output files without ever destroying one by surprise.

An existing output is refused unless forced, and never may an output be one of the verb's own
inputs (compared by inode, so through links too), forced or not. The output is written to a
temporary file beside it and renamed into place once complete: a verb that fails halfway, or
is killed, leaves the user's name untouched (at most a hidden ``.NAME.*.part`` file).
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
from typing import BinaryIO, Iterator, Sequence

__all__ = ["why_not_write", "written_at_the_end"]


def why_not_write(output: str | os.PathLike[str], force: bool,
                  inputs: Sequence[str | os.PathLike[str]] = ()) -> str | None:
    """Why ``output`` must not be written (one line), or None."""
    for source in inputs:
        if _same_file(source, output):
            return f"{os.fspath(output)} is the input {os.fspath(source)}: give another output"
    if not force and os.path.lexists(output):
        return f"{os.fspath(output)} exists: give another output, or --force to replace it"
    return None


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False


@contextlib.contextmanager
def written_at_the_end(output: str | os.PathLike[str], force: bool = False) -> Iterator[BinaryIO]:
    """A new file beside ``output``, which becomes ``output`` when the block ends without an
    exception (replacing an existing one only with ``force``), and is removed otherwise."""
    output = os.fspath(output)
    directory, name = os.path.split(os.path.abspath(output))
    part = os.path.join(directory, f".{name}.{secrets.token_hex(4)}.part")
    fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
        _into_place(part, output, force)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(part)
        raise


def _into_place(part: str, output: str, force: bool) -> None:
    if force:
        os.replace(part, output)
        return
    try:
        os.link(part, output)  # fails if an output appeared meanwhile: never replaced by surprise
    except OSError as e:
        if e.errno == errno.EEXIST or os.path.lexists(output):
            raise FileExistsError(errno.EEXIST, "exists: give another output, or --force to replace it",
                                  output) from None
        os.rename(part, output)  # a file system without hard links
        return
    os.unlink(part)
