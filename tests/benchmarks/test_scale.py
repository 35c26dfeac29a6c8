"""benchmarks/scale.py's lockstep row: a real launcher, its clock master observed through the
runtime's TickObserver, gives a profile whose parts are those of the ticks it measured."""

from __future__ import annotations

from benchmarks.scale import TickStamps, measure_lockstep


def test_tick_stamps_mark_ticks_counted_from_the_first_one_seen():
    stamps = TickStamps(marks=(2, 5))
    for tick in range(7, 11):  # set on a master that had ticked already: it first sees tick 7
        stamps.on_tick_start(tick)
        stamps.on_tick_sending(tick)
        stamps.on_report(tick, "idle0")
    assert stamps.first_tick == 7
    assert stamps.marks[2].is_set() and not stamps.marks[5].is_set()
    assert sorted(stamps.sent_s) == [7, 8, 9, 10] and stamps.reported_s[9].keys() == {"idle0"}
    assert all(stamps.begun_s[t] <= stamps.sent_s[t] <= stamps.reported_s[t]["idle0"] for t in stamps.sent_s)


def test_the_lockstep_profile_of_two_participants_covers_the_measured_ticks_and_each_report():
    ticks = 1000  # enough CPU for /proc's 10 ms accounting to see every process's share
    p = measure_lockstep(2, ticks)
    assert ticks - 2 <= p["ticks"] <= ticks  # intervals between ticks of the window, all stamped
    assert sorted(p["per_participant_ms"]) == ["idle0", "idle1"]
    assert len(p["report_rank_ms"]) == 2 and p["report_rank_ms"][0] <= p["report_rank_ms"][1]
    assert p["to_last_report_ms"] == p["report_rank_ms"][1]
    assert p["cpu_ms_per_tick"]["all"] > p["cpu_ms_per_tick"]["launcher"] > 0
    assert p["packing_ms"] >= 0 and p["wake_up_ms"] >= 0
