"""Merging taps: what :class:`TapSamples` gives equals what the merged MCAP file holds (order,
log times that never go back, bytes); the merge in a child process (:class:`MergeJob`) writes the
same file, says how far it is, and a merge that cannot write says why in one line and leaves the
taps as they were."""

import os
import signal
from pathlib import Path

import msgpack
import pytest

from genomz.record.merge import TapSamples, merge_taps
from genomz.record.merge_job import MergeFailed, MergeJob
from genomz.record.reader import RecordingReader
from genomz.transport import pack_sample

NS = "merge_test"


def write_tap(path: Path, samples: list[tuple[str, int, bytes]]) -> Path:
    """A tap file as a process writes it: ``["sample", key, log_ns, data]`` records."""
    with open(path, "wb") as f:
        for key, log_ns, data in samples:
            f.write(msgpack.packb(["sample", key, log_ns, data], use_bin_type=True))
    return path


def two_taps(folder: Path) -> list[Path]:
    """Two processes' taps; the second's third sample stamped a little before the first's
    sample merged ahead of it (stamps taken on two threads), and two samples at the same time."""
    a = [(f"{NS}/a/port/x", 1_000 + 10 * i, pack_sample(i, i, {"i": i})) for i in range(50)]
    b = [(f"{NS}/b/port/y", 1_005 + 10 * i, pack_sample(i, i, [i, -i])) for i in range(50)]
    b[2] = (b[2][0], 1_012, b[2][2])  # stamped before b's sample at 1 015, which comes before it
    b[10] = (b[10][0], 1_100, b[10][2])  # the same time as a's 11th
    return [write_tap(folder / "a.tap", a), write_tap(folder / "b.tap", b)]


def recorded(path: Path, keys: list[str]) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {k: [] for k in keys}
    for m in RecordingReader(path).messages():
        if m.topic in out:
            out[m.topic].append((m.message.log_time, bytes(m.message.data)))
    return out


def test_tap_samples_are_what_the_merged_file_holds(tmp_path):
    taps = two_taps(tmp_path)
    taps.append(write_tap(tmp_path / "c.tap", [(f"{NS}/c/port/z", 990, pack_sample(0, 0, 1)),
                                               (f"{NS}/c/port/z", 2_000, pack_sample(1, 1, 2))]))
    merge_taps(taps, tmp_path / "s.mcap", NS)
    keys = [f"{NS}/a/port/x", f"{NS}/b/port/y", f"{NS}/c/port/z", f"{NS}/never/port/w"]
    in_memory = TapSamples(taps).of(keys)
    assert in_memory == recorded(tmp_path / "s.mcap", keys)
    assert in_memory[f"{NS}/never/port/w"] == []
    times = [t for t, _ in in_memory[f"{NS}/b/port/y"]]
    assert times[:3] == [1_005, 1_015, 1_015] and times == sorted(times)  # it took the time merged ahead of it


def test_a_merge_job_writes_the_file_merge_taps_writes_and_says_how_far_it_is(tmp_path):
    taps = two_taps(tmp_path)
    job = MergeJob(taps, tmp_path / "job.mcap", NS, [f"{NS}/**"], {"deployment": {"text": "x"}}, "genomz test")
    stats = job.wait()
    direct = merge_taps(taps, tmp_path / "direct.mcap", NS)
    assert stats.messages == direct.messages == {f"{NS}/a/port/x": 50, f"{NS}/b/port/y": 50}
    assert stats.damage == [] and job.elapsed_s is not None and job.progress_text() == "done"
    keys = list(stats.messages)
    assert recorded(tmp_path / "job.mcap", keys) == recorded(tmp_path / "direct.mcap", keys)
    assert all(t.exists() for t in taps)  # the job never removes its taps: the launcher does, once told


def test_a_merge_job_that_cannot_write_says_why_in_one_line_and_leaves_the_taps(tmp_path):
    taps = two_taps(tmp_path)
    before = [t.read_bytes() for t in taps]
    with pytest.raises(MergeFailed) as failed:
        MergeJob(taps, tmp_path / "no such folder" / "s.mcap", NS, [], {}, "").wait()
    assert "no such file or directory" in str(failed.value).lower() and "\n" not in str(failed.value)
    assert [t.read_bytes() for t in taps] == before
    assert not list(tmp_path.glob("**/*.mcap")) and not list(tmp_path.glob("**/.*.part"))


def test_a_merge_job_killed_is_a_failed_merge_not_a_hang(tmp_path):
    """Killed before it reads its job, which is more than a pipe holds: the write breaks."""
    taps = two_taps(tmp_path)
    big = {"genomz.deployment": {"path": "d.toml", "text": "x" * 2**20}}
    job = MergeJob(taps, tmp_path / "s.mcap", NS, [], big, "", preexec=lambda: os.kill(os.getpid(), signal.SIGKILL))
    with pytest.raises(MergeFailed, match="the merging process failed: exit status -9"):
        job.wait()
    assert all(t.exists() for t in taps)


def test_a_damaged_tap_is_merged_up_to_its_damage_through_the_job(tmp_path):
    taps = two_taps(tmp_path)
    with open(taps[1], "ab") as f:
        f.write(msgpack.packb({"not": "a record"}))
    stats = MergeJob(taps, tmp_path / "s.mcap", NS, [], {}, "").wait()
    assert stats.messages == {f"{NS}/a/port/x": 50, f"{NS}/b/port/y": 50}
    assert len(stats.damage) == 1 and "b.tap: record 51" in stats.damage[0]
