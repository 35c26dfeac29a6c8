"""Recording never harms the run: a disk error (no space, read-only, quota, I/O) stops a tap or
the recorder, what reached the disk stays readable, what comes after is counted, and the error
never reaches the thread that published. Real full and read-only file systems (tmpfs) where we
may mount them, injected errors otherwise and for the errors a tmpfs cannot give."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import pytest

import genomz
import genomz.record.tap as tap_module
import genomz.record.writer as writer_module
from genomz.record.writer import Recorder
from genomz.record.reader import RecordingReader
from genomz.record.stop_notice import RecordingStopped, StopNoticeListener
from genomz.record.tap import Tap, read_tap
from genomz.transport import pack_sample
from tests.support import ROOT, unique_ns, wait_for
from tests.tmpfs_support import CAN_MOUNT, fill, tmpfs

PAYLOAD_BYTES = 1024
FLUSH_S = 0.02
REASONS = {errno.ENOSPC: "no space left on device", errno.EROFS: "read-only file system",
           errno.EDQUOT: "disk quota exceeded", errno.EIO: "input/output error"}


def failing_after(limit_bytes: int, err: int, real_write=os.write):
    """An ``os.write`` that writes ``limit_bytes`` in all, then fails with ``err``."""
    written = [0]

    def write(fd: int, data) -> int:
        room = limit_bytes - written[0]
        if room <= 0:
            raise OSError(err, os.strerror(err))
        n = real_write(fd, bytes(data[:room]))
        written[0] += n
        return n
    return write


def publish_like_a_task(tap: Tap, until: threading.Event, max_samples: int = 5000) -> tuple[int, list[BaseException]]:
    """Samples at a steady pace from a thread of its own, as an exec task publishes; how many,
    and whatever the tap raised into it."""
    raised: list[BaseException] = []
    sent = [0]

    def task() -> None:
        try:
            for seq in range(1, max_samples + 1):
                tap.sample("t/demo/port/Mobile", pack_sample(seq * 0.01, seq, os.urandom(PAYLOAD_BYTES)))
                sent[0] = seq
                if until.is_set():
                    return
                time.sleep(0.0005)
        except BaseException as e:  # what the exec task would die of
            raised.append(e)

    thread = threading.Thread(target=task)
    thread.start()
    thread.join(60)
    return sent[0], raised


def assert_kept_a_readable_prefix(path: Path, published: int) -> int:
    _, samples = read_tap(path)
    seqs = [msgpack.unpackb(data)[1] for _, _, data in samples]
    assert seqs and seqs == list(range(1, len(seqs) + 1)) and len(seqs) < published
    return len(seqs)


@pytest.fixture
def small_disk(tmp_path, monkeypatch):
    """A folder whose file system fills after 64 KiB: a real tmpfs where we may mount one,
    else an injected ENOSPC after as many bytes."""
    if CAN_MOUNT:
        with tmpfs(tmp_path / "disk", "64k") as disk:
            yield disk
    else:
        monkeypatch.setattr(tap_module.os, "write", failing_after(64 * 1024, errno.ENOSPC))
        (tmp_path / "disk").mkdir()
        yield tmp_path / "disk"


def test_a_tap_on_a_full_disk_stops_keeps_what_it_wrote_and_never_raises_into_the_task(small_disk):
    tap = Tap(small_disk / "p.tap", flush_period_s=FLUSH_S)
    stopped = threading.Event()
    watcher = threading.Thread(target=lambda: wait_for(lambda: tap.stopped is not None, 30) and stopped.set())
    watcher.start()
    sent, raised = publish_like_a_task(tap, stopped)
    watcher.join()
    time.sleep(5 * FLUSH_S)
    more = 20
    for seq in range(sent + 1, sent + 1 + more):  # after the stop: dropped and counted, silently
        tap.sample("t/demo/port/Mobile", pack_sample(0.0, seq, b"x"))
    tap.close()
    assert raised == []
    assert tap.stopped is not None and tap.stopped.reason == "no space left on device"
    kept = assert_kept_a_readable_prefix(small_disk / "p.tap", sent + more)
    assert tap.dropped == sent + more - kept


@pytest.mark.parametrize("err", sorted(REASONS))
def test_any_disk_error_stops_a_tap_in_its_own_words(tmp_path, monkeypatch, err):
    monkeypatch.setattr(tap_module.os, "write", failing_after(20_000, err))
    tap = Tap(tmp_path / "p.tap", flush_period_s=FLUSH_S)
    stopped = threading.Event()
    threading.Thread(target=lambda: wait_for(lambda: tap.stopped is not None, 30) and stopped.set()).start()
    sent, raised = publish_like_a_task(tap, stopped)
    tap.close()
    assert raised == [] and tap.stopped is not None and tap.stopped.reason == REASONS[err]
    assert_kept_a_readable_prefix(tmp_path / "p.tap", sent)


def test_a_tap_that_cannot_even_open_its_file_takes_samples_and_drops_them(tmp_path, monkeypatch):
    if CAN_MOUNT:
        folder = tmp_path / "ro"
        mounted = tmpfs(folder, "64k", read_only=True)
        mounted.__enter__()
    else:
        folder = tmp_path
        monkeypatch.setattr(tap_module.os, "open", lambda *a, **k: (_ for _ in ()).throw(OSError(errno.EROFS, "ro")))
        mounted = None
    try:
        tap = Tap(folder / "p.tap", flush_period_s=FLUSH_S)
        for seq in range(1, 11):
            tap.sample("t/demo/port/Mobile", pack_sample(0.0, seq, b"x"))
        tap.close()
    finally:
        if mounted is not None:
            mounted.__exit__(None, None, None)
    assert tap.stopped is not None and tap.stopped.reason == "read-only file system" and tap.dropped == 10


def test_the_launcher_of_the_folder_hears_of_a_stopped_tap_once_and_of_what_it_dropped(tmp_path, monkeypatch):
    heard: list[RecordingStopped] = []
    listener = StopNoticeListener(tmp_path, heard.append)
    assert listener.listening and not StopNoticeListener(tmp_path, heard.append).listening  # one per folder
    monkeypatch.setattr(tap_module.os, "write", failing_after(5_000, errno.ENOSPC))
    tap = Tap(tmp_path / "motion.tap", flush_period_s=FLUSH_S)
    stopped = threading.Event()
    threading.Thread(target=lambda: wait_for(lambda: tap.stopped is not None, 30) and stopped.set()).start()
    publish_like_a_task(tap, stopped)
    tap.close()
    listener.close()
    assert [h.file for h in heard] == ["motion.tap", "motion.tap"]  # when it stopped, when it closed
    assert heard[0].reason == "no space left on device" and heard[-1].dropped == tap.dropped > 0
    assert heard[0].line().startswith("recording stopped: no space left on device (motion.tap, ")


# -- the recorder ------------------------------------------------------------------------------
class _FailingFile:
    """A file that takes ``limit_bytes`` and then fails every write with ``err``."""

    def __init__(self, path: str, mode: str, limit_bytes: int, err: int):
        self._file = open(path, mode)
        self._room, self._err = limit_bytes, err

    def write(self, data) -> int:
        if len(data) > self._room:
            self._file.write(bytes(data[:max(0, self._room)]))
            self._room = 0
            raise OSError(self._err, os.strerror(self._err))
        self._room -= len(data)
        return self._file.write(data)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


@pytest.mark.parametrize("err", [errno.EIO, errno.EDQUOT])
def test_the_recorder_stops_on_a_disk_error_and_its_file_keeps_what_was_written(tmp_path, monkeypatch, err):
    ns = unique_ns("rec_diskerr")
    monkeypatch.setattr(writer_module, "open", lambda path, mode: _FailingFile(path, mode, 40_000, err), raising=False)
    path = tmp_path / "out.mcap"
    with genomz.connect(ns=ns) as client:
        recorder = Recorder(path, ns, session=client.session, flush_period_s=0.05).start()
        try:
            time.sleep(0.3)
            for seq in range(1, 2001):
                client.session.put(f"{ns}/fake/port/X", pack_sample(seq * 0.01, seq, os.urandom(200)))
                if seq % 100 == 0:
                    time.sleep(0.06)  # a chunk at a time
                if recorder.stopped_event.is_set():
                    break
            assert wait_for(recorder.stopped_event.is_set, 20)
        finally:
            stats = recorder.stop()
    assert stats.stopped is not None and stats.stopped.reason == REASONS[err] and stats.stopped.dropped >= 0
    reader = RecordingReader(path)
    seqs = [msgpack.unpackb(m.message.data)[1] for m in reader.messages()]
    assert not reader.closed and seqs and seqs == list(range(1, len(seqs) + 1))


@pytest.mark.skipif(not CAN_MOUNT, reason="needs a tmpfs mount (root)")
def test_genomz_record_on_a_full_disk_says_so_in_one_line_and_exits_1(tmp_path):
    ns = unique_ns("rec_full")
    with tmpfs(tmp_path / "disk", "128k") as disk, genomz.connect(ns=ns) as client:
        path = disk / "out.mcap"
        proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "record", "-o", str(path), "--ns", ns],
                                cwd=ROOT, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stderr.readline().startswith("recording")
            time.sleep(0.5)
            seq = 0
            while proc.poll() is None and seq < 20_000:
                seq += 1
                client.session.put(f"{ns}/fake/port/X", pack_sample(seq * 0.01, seq, os.urandom(200)))
                time.sleep(0.004 if seq < 250 else 0.0002)  # a second of chunks that fit, then a flood
            _, err = proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.communicate(timeout=30)
        assert proc.returncode == 1, err
        assert "Traceback" not in err
        failures = [line for line in err.splitlines() if line.startswith("genomz record: ")]
        assert len(failures) == 1 and "recording stopped: no space left on device (out.mcap, " in failures[0]
        reader = RecordingReader(path)
        seqs = [msgpack.unpackb(m.message.data)[1] for m in reader.messages()]
        assert seqs == list(range(1, len(seqs) + 1)) and 0 < len(seqs) < seq
