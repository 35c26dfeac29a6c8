"""``genomz export --time wall`` of a real mission: the recorded arrival times, kept."""

from __future__ import annotations

import pytest

from genomz.record.reader import RecordingReader
from tests.genomz.foxglove.export_support import export


@pytest.fixture(scope="module")
def run(nominal_mission):
    assert nominal_mission.returncode == 0, nominal_mission.output[-3000:]
    return nominal_mission.run_dir


@pytest.fixture(scope="module")
def exported(run):
    return export(run / "session.mcap", run / "wall.mcap", "--view", "h2bis.views.foxglove", "--time", "wall")


def test_wall_time_keeps_the_recorded_times(exported, run):
    assert exported.stats["time"] == "wall"
    recorded = {}
    for m in RecordingReader(run / "session.mcap").messages():
        recorded.setdefault(m.topic, []).append((m.message.log_time, m.message.publish_time))
    for topic, messages in exported.messages.items():
        key = exported.channels[topic].metadata.get("key")
        if key is not None:
            assert sorted((m.log_time, m.publish_time) for m in messages) == sorted(recorded[key]), topic
    first = min(t for times in recorded.values() for t, _ in times)
    last = max(t for times in recorded.values() for t, _ in times)
    tf = exported.messages["/tf"]
    assert first <= tf[0].log_time and tf[-1].log_time <= last
    sources = {t for topic in ("/twin/truth", "/twin/arm_encoders")
               for t, _ in recorded[exported.channels[topic].metadata["key"]]}
    assert {m.log_time for m in tf} <= sources  # each frame at its sample's arrival
    transforms = exported.decoded("/tf")[-1]["transforms"]
    stamp = transforms[0]["timestamp"]
    assert stamp["seconds"] * 10**9 + stamp["nanos"] == pytest.approx(tf[-1].log_time, abs=1000)
