"""A deployment's recording (``[record]``): through taps merged at the end, or by a recorder
process that subscribes; a disk error stops the recording, never the run."""

from __future__ import annotations

import contextlib
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable, TextIO

from genomz.deploy.phase import Phase
from genomz.deploy.spawn import LaunchError
from genomz.deploy.specs import Deployment
from genomz.procs import stop_processes
from genomz.record.filters import FilterError, record_filter
from genomz.record.layout import META_DEPLOYMENT
from genomz.record.stop_notice import RecordingStopped, StopNoticeListener, disk_error_text
from genomz.record.merge import TapSamples
from genomz.record.merge_job import MergeFailed, MergeJob
from genomz.record.tap import TAP_SUFFIX, Tap
from genomz.record.writer import RecordingStats

__all__ = ["Recording", "RECORDER_DRAIN_S"]

RECORDER_DRAIN_S = 0.3
"""Time given to the recorder for the messages still travelling to it when the run ends."""
RECORDER_STOP_S = 30.0
"""Time the recorder has to close its file after SIGINT, before SIGKILL."""


class Recording:
    """What records the run, from :meth:`start` to :meth:`stop_recorder`, :meth:`start_merge` and
    :meth:`finish_merge`."""

    def __init__(self, d: Deployment, run_dir: Path, say: Callable[[str], None]):
        self.d = d
        self.run_dir = run_dir
        self._say = say
        self.recorder: subprocess.Popen | None = None
        self.tap: Tap | None = None
        """The launcher's own tap (the clock's ticks), when the processes record through taps."""
        self._stop_notices: StopNoticeListener | None = None
        self._lock = threading.Lock()
        self.stopped: dict[str, RecordingStopped] = {}
        """The taps (or the recorder) a disk error stopped, by file, as they last said."""
        self.merge_s: float | None = None
        """How long merging the taps took, once merged."""
        self.stats: RecordingStats | None = None
        """What the merged recording holds, once merged."""
        self._taps: list[Path] = []
        """The taps being merged."""
        self._merge: MergeJob | None = None
        self.failure: str | None = None
        """Why the recording asked for is not whole (a disk error stopped a writer, the recorder
        ended early, the merge failed), in a few words; None while it is."""

    def start(self, env: dict[str, str], preexec: Callable[[], None], timeout_s: float) -> None:
        """Through taps, merged at the end; or in a process of its own that subscribes (in the
        launcher it would take the GIL from the clock master at every message: measured, the
        mission ran 35 % slower), started with ``env`` and ``preexec`` and given ``timeout_s``
        to start. A disk error stops the recording, not the run: the taps and the recorder
        tell the launcher (:meth:`_on_stopped`)."""
        rec = self.d.record
        if rec is None or not rec.enabled:
            return
        path = self.run_dir / rec.path
        self._stop_notices = StopNoticeListener(self.run_dir, self._on_stopped)
        if not rec.by_subscriber:
            self.tap = Tap(self.tap_path("launcher"), self.tap_key_exprs())
            self._say(f"recording to {path} (each process taps what it publishes; merged at the end)")
            return
        log_file = self.run_dir / "recorder.log"
        self.recorder_log = open(log_file, "w", buffering=1)
        self.recorder = subprocess.Popen(
            [sys.executable, "-m", "genomz.cli", "record", "-o", str(path), "--ns", self.d.namespace,
             "--deployment", str(self.run_dir / "deployment.toml"), "--notice-dir", str(self.run_dir),
             "--wait", *rec.topics],  # --wait: the filters may name components not started yet
            stdout=self.recorder_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=env, preexec_fn=preexec)
        deadline = time.monotonic() + timeout_s
        while "recording " not in log_file.read_text():
            if self.recorder.poll() is not None or time.monotonic() > deadline:
                raise LaunchError(f"the recorder did not start\n{log_file.read_text()}")
            time.sleep(0.05)
        self._say(f"recording to {path}")

    def tap_path(self, name: str) -> Path:
        return self.run_dir / f"{name}{TAP_SUFFIX}"

    def tap_plan(self, name: str) -> dict | None:
        """What process ``name``'s plan says of its tap: none unless the processes record through taps."""
        if self.tap is None:
            return None
        assert self.d.record is not None
        return {"path": str(self.tap_path(name)), "key_exprs": self.tap_key_exprs()}

    def tap_key_exprs(self) -> list[str]:
        """``[record] topics`` as the taps' key expressions: ``comp/port`` (``demo/*``,
        ``*/Mobile``) as on the command line, or key expressions starting with the namespace."""
        assert self.d.record is not None
        try:
            return [record_filter(t, self.d.namespace).key_expr for t in self.d.record.topics]
        except FilterError as e:
            raise LaunchError(f"[record] topics: {e}") from None

    def _on_stopped(self, stopped: RecordingStopped) -> None:
        """From the notices' thread: the first disk error is said once, plainly; the mission goes on."""
        with self._lock:
            first = not self.stopped
            self.stopped[stopped.file] = stopped
        if first:
            rec = self.d.record
            assert rec is not None
            self._failed(f"{stopped.reason}: {stopped.file} stopped")
            first_of = f"; {stopped.file} stopped first" if stopped.file != Path(rec.path).name else ""
            self._say(f"{stopped.line(rec.path)}{first_of}, the mission goes on")

    def _close_stop_notices(self) -> None:
        """Once every writer has stopped: how much the disk error cost."""
        if self._stop_notices is None:
            return
        self._stop_notices.close()
        self._stop_notices = None
        dropped = {f: s.dropped for f, s in self.stopped.items() if s.dropped}
        if dropped:
            self._say(f"recording: {sum(dropped.values())} messages dropped after the disk error ("
                      + ", ".join(f"{f} {n}" for f, n in dropped.items()) + ")")

    def stop_recorder(self) -> None:
        """After the components went: the recorder gets what was still in flight to it, then SIGINT."""
        if self.recorder is None:
            return
        if self.recorder.poll() is None:
            time.sleep(RECORDER_DRAIN_S)
        else:
            self._failed(f"the recorder ended early (exit code {self.recorder.returncode})")
        stop_processes([self.recorder], [(signal.SIGINT, RECORDER_STOP_S), (signal.SIGKILL, 0.0)])
        with contextlib.suppress(OSError):
            self.recorder_log.close()
        self._close_stop_notices()

    def start_merge(self, processes: list[str], preexec: Callable[[], None]) -> None:
        """Every process has stopped (its tap closed or cut short): their taps start merging
        into one MCAP file, in a child process started with ``preexec`` (which a Ctrl-C does
        not reach: the taps stay until the file is whole), while the launcher goes on."""
        if self.tap is None:
            return
        self.tap.close()
        self._close_stop_notices()
        rec = self.d.record
        assert rec is not None
        self._taps = [t for t in [self.tap.path, *(self.tap_path(n) for n in processes)] if t.exists()]
        metadata = {META_DEPLOYMENT: {"path": str(self.run_dir / "deployment.toml"), "text": self.d.text}}

        def set_up() -> None:
            preexec()
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            self._merge = MergeJob(self._taps, self.run_dir / rec.path, self.d.namespace, self.tap_key_exprs(),
                                   metadata, shlex.join(["genomz", *sys.argv[1:]]), set_up)
        except OSError as e:
            self._merge_failed(disk_error_text(e))

    def recorded(self) -> TapSamples | None:
        """The taps as the merged file will hold them, for the report (None: not through taps)."""
        return TapSamples(self._taps) if self._taps else None

    def merge_progress(self) -> str:
        """``merging 6 taps 40 %`` while it merges; empty otherwise."""
        if self._merge is None or self._merge.elapsed_s is not None:
            return ""
        return f"merging {len(self._taps)} taps {self._merge.progress_text()}".rstrip()

    def finish_merge(self, live: TextIO | None = None) -> None:
        """Once the merge has ended (its progress redrawn on ``live``, a terminal, meanwhile):
        what it wrote, the taps removed; or, if it failed, why, the taps kept."""
        job, self._merge = self._merge, None
        if job is None:
            return
        with Phase(f"merging {len(self._taps)} taps into {job.path.name}", live, job.progress_text):
            try:
                stats = job.wait()
            except MergeFailed as e:
                self._merge_failed(str(e))
                return
        for t in self._taps:
            with contextlib.suppress(OSError):
                t.unlink()
        self.merge_s, self.stats = job.elapsed_s, stats
        self._say(f"merged {len(self._taps)} taps in {job.elapsed_s:.1f} s: recorded {stats.total} messages on "
                  f"{len(stats.messages)} channels into {job.path}")
        for damage in stats.damage:
            self._say(f"recording: {damage}: merged what came before")

    def _failed(self, why: str) -> None:
        """The first reason the recording is not whole is the one kept."""
        with self._lock:
            self.failure = self.failure or why

    def _merge_failed(self, reason: str) -> None:
        assert self.d.record is not None
        self._failed(f"merging failed: {reason}")
        self._say(f"recording: merging the taps into {self.run_dir / self.d.record.path} failed ({reason}); they stay "
                  f"in {self.run_dir} (genomz merge {self.run_dir} once there is room)")
