""":func:`~genomz.record.merge.merge_taps` in a process of its own, so that the launcher's
report runs on the other core meanwhile (docs/deployment.md, "After the run").

The parent gives the job as one JSON object on the child's stdin; the child answers one JSON
object a line on its stdout: ``{"written": n, "total": m}`` as it goes, then
``{"stats": {...}}`` or ``{"error": "one line"}``. Every line is checked: a child that dies, or
says something else, is a failed merge (the taps stay)::

    python -m genomz.record.merge_job < job.json
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, Mapping, Sequence

from genomz.record.writer import RecordingStats

__all__ = ["MergeJob", "MergeFailed"]

EXIT_FAILED = 1


class MergeFailed(Exception):
    """Why the merge did not write its file, in one line."""


class MergeJob:
    """The taps ``taps`` merging into ``path`` in a child process started with ``preexec``
    (its cores, its signals) from construction; :meth:`wait` for its stats."""

    def __init__(self, taps: Sequence[Path], path: Path, ns: str, key_exprs: Sequence[str],
                 metadata: Mapping[str, Mapping[str, str]], command: str,
                 preexec: Callable[[], None] | None = None):
        self.path = path
        self.written = 0
        self.total = 0
        self.elapsed_s: float | None = None
        """From the start to the child's last word, once it has ended."""
        self._started = time.monotonic()
        self._answer: dict | None = None
        self._stderr = b""
        self._proc = subprocess.Popen([sys.executable, "-m", "genomz.record.merge_job"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=preexec)
        job = {"taps": [str(t) for t in taps], "path": str(path), "ns": ns, "key_exprs": list(key_exprs),
               "metadata": {k: dict(v) for k, v in metadata.items()}, "command": command}
        self._give(json.dumps(job).encode())
        self._listeners = [threading.Thread(target=self._listen, name="merge-job", daemon=True),
                           threading.Thread(target=self._read_stderr, name="merge-job-stderr", daemon=True)]
        for listener in self._listeners:
            listener.start()

    def _give(self, job: bytes) -> None:
        """The job on the child's stdin, then closed; a child already dead (a broken pipe) is
        not an error here: :meth:`wait` says it failed."""
        stdin = self._proc.stdin
        assert stdin is not None
        try:
            stdin.write(job)
            stdin.close()
        except BrokenPipeError:
            with contextlib.suppress(OSError):
                stdin.close()  # the file is closed even when its last flush fails

    @property
    def pid(self) -> int:
        return self._proc.pid

    def progress_text(self) -> str:
        """``40 %`` as it goes; ``done`` once the child has ended."""
        if self.elapsed_s is not None:
            return "done"
        return f"{100 * self.written // self.total} %" if self.total else ""

    def wait(self) -> RecordingStats:
        """Its stats once it has ended; :class:`MergeFailed` if it did not write its file."""
        for listener in self._listeners:
            listener.join()
        code = self._proc.wait()
        answer = self._answer or {}
        if "error" in answer:
            raise MergeFailed(str(answer["error"]))
        stats = answer.get("stats")
        if code != 0 or not isinstance(stats, dict):
            stderr = self._stderr.decode(errors="replace").strip()
            last = stderr.splitlines()[-1] if stderr else f"exit status {code}"
            raise MergeFailed(f"the merging process failed: {last[:200]}")
        return _stats_of(stats)

    def _listen(self) -> None:
        """The child's lines, until it closes its stdout."""
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            try:
                said = json.loads(line)
            except ValueError:
                continue
            if not isinstance(said, dict):
                continue
            if isinstance(said.get("written"), int) and isinstance(said.get("total"), int):
                self.written, self.total = said["written"], said["total"]
            elif "stats" in said or "error" in said:
                self._answer = said
        self.elapsed_s = time.monotonic() - self._started

    def _read_stderr(self) -> None:
        assert self._proc.stderr is not None
        self._stderr = self._proc.stderr.read()


def _stats_of(stats: dict) -> RecordingStats:
    messages, gaps, damage = stats.get("messages"), stats.get("gaps"), stats.get("damage")
    if not (isinstance(messages, dict) and isinstance(gaps, dict) and isinstance(damage, list)):
        raise MergeFailed("the merging process answered stats that are not stats")
    return RecordingStats({str(k): int(v) for k, v in messages.items()}, {str(k): int(v) for k, v in gaps.items()},
                          damage=[str(d) for d in damage])


def _say(**what: object) -> None:
    sys.stdout.write(json.dumps(what) + "\n")
    sys.stdout.flush()


def main() -> int:
    """The child: the job from stdin, its progress and its answer on stdout."""
    from genomz.record.merge import merge_taps
    from genomz.record.stop_notice import disk_error_text

    job = json.loads(sys.stdin.read())
    try:
        stats = merge_taps(job["taps"], job["path"], job["ns"], job["key_exprs"], metadata=job["metadata"],
                           command=job["command"], progress=lambda written, total: _say(written=written, total=total))
    except (OSError, ValueError) as e:
        _say(error=disk_error_text(e) if isinstance(e, OSError) else str(e))
        return EXIT_FAILED
    _say(stats={"messages": stats.messages, "gaps": stats.gaps, "damage": stats.damage})
    return 0


if __name__ == "__main__":
    sys.exit(main())
