"""No silent destruction: record and export refuse an existing output unless --force, export
never writes over its own input, and a refused or failed verb leaves every file as it was."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import genomz.foxglove.export as export_module
from genomz.record.reader import RecordingReader
from tests.record_support import make_recording
from tests.support import ROOT, unique_ns


def genomz(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "genomz.cli", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def count(path: Path) -> int:
    return sum(1 for _ in RecordingReader(path).messages())


@pytest.fixture
def recording(tmp_path) -> Path:
    return make_recording(tmp_path / "a.mcap")


def assert_refused(done: subprocess.CompletedProcess, verb: str, *words: str) -> None:
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"genomz {verb}: ") and "Traceback" not in done.stderr
    assert all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize("force", [False, True])
def test_export_never_writes_over_its_own_input_even_through_a_link(recording, force):
    before = recording.read_bytes()
    link = recording.with_name("link.mcap")
    os.link(recording, link)
    for output in (recording, link):
        done = genomz("export", str(recording), "-o", str(output), *(["--force"] if force else []))
        assert_refused(done, "export", "is the input")
    assert recording.read_bytes() == before
    assert sorted(p.name for p in recording.parent.iterdir()) == ["a.mcap", "link.mcap"]


def test_export_refuses_an_existing_output_unless_forced(recording, tmp_path):
    existing = tmp_path / "earlier.json.mcap"
    existing.write_bytes(b"an earlier export")
    done = genomz("export", str(recording), "-o", str(existing))
    assert_refused(done, "export", "exists", "--force")
    assert existing.read_bytes() == b"an earlier export"
    forced = genomz("export", str(recording), "-o", str(existing), "--force")
    assert forced.returncode == 0, forced.stderr
    assert count(existing) == count(recording)


def test_a_failed_export_leaves_nothing_under_the_output_name(recording, tmp_path, monkeypatch):
    def fail_halfway(reader, writer, stats):
        for i, _ in enumerate(reader.messages()):
            if i == 100:
                raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(export_module, "_export_messages", fail_halfway)
    output = tmp_path / "out.mcap"
    with pytest.raises(OSError):
        export_module.export_json(recording, output)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap"]  # no half file, no temporary one


def test_record_refuses_an_existing_output_and_leaves_it_byte_for_byte(recording):
    before = recording.read_bytes()
    done = genomz("record", "-o", str(recording), "--ns", unique_ns("rec_refuse"))
    assert_refused(done, "record", "exists", "--force")
    assert recording.read_bytes() == before


def test_record_with_force_replaces_an_existing_output(recording):
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "record", "-o", str(recording), "--force",
                             "--ns", unique_ns("rec_force")], cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert line.startswith("recording"), line
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    reader = RecordingReader(recording)
    assert sum(1 for _ in reader.messages()) == 0 and reader.closed  # the new, empty recording
