"""A task's permanent cycle codel: runs every period, before the activities, and survives errors."""

import time

import pytest

from genomz.model import Activity, Codel, Component, DeclarationError, Field, Port, Task
from genomz.runtime.host import ComponentHost
from tests.support import unique_ns


def count(ids, port) -> None:
    ids.cycles = ids.cycles + 1
    port.cycles.write(ids.cycles)
    if ids.cycles == 3:
        raise RuntimeError("one bad period")


def watch_start(ids, output) -> str:
    output.seen_first = ids.cycles
    return "pause::watch"


def watch(ids, output) -> str:
    output.seen_second = ids.cycles
    return "ether"


COMPONENT = Component(
    name="cycler",
    ids={"cycles": Field(int, 0)},
    ports=[Port.out("cycles", int)],
    tasks=[Task("loop", period_s=0.005, cycle=Codel(count, reads=["ids.cycles"],
                                                     writes=["ids.cycles", "port.cycles"]))],
    services=[Activity("Watch", task="loop", outputs={"seen_first": int, "seen_second": int},
                       codels=[Codel(watch_start, yields=["pause::watch"], reads=["ids.cycles"],
                                     writes=["output.seen_first"]),
                               Codel(watch, states=["watch"], reads=["ids.cycles"],
                                     writes=["output.seen_second"])])],
)


def test_the_cycle_codel_runs_every_period_before_the_activities_and_outlives_an_error():
    logs = []
    host = ComponentHost(COMPONENT, ns=unique_ns("cycle"), log=logs.append).start()
    try:
        time.sleep(0.1)
        inst = host._start_activity(host._plans["Watch"], {})
        assert inst["status"] == "sent"
        time.sleep(0.05)
        reply = host.results.status(inst["id"])
        cycles = host.ids.values["cycles"]
    finally:
        host.shutdown()
    assert cycles >= 10  # 0.15 s at 5 ms, the third one raised
    assert reply["output"]["seen_second"] == reply["output"]["seen_first"] + 1
    assert any("one bad period" in m for m in logs)


def test_a_cycle_codel_needs_a_periodic_task():
    with pytest.raises(DeclarationError, match="cycle codel needs a period"):
        Component(name="bad", ids={"cycles": Field(int, 0)}, ports=[Port.out("cycles", int)],
                  tasks=[Task("loop", cycle=Codel(count, reads=["ids.cycles"],
                                                  writes=["ids.cycles", "port.cycles"]))]).check()
