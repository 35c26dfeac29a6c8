"""An activity's state machine, stepped by hand: what each yield does, and how it ends."""

from __future__ import annotations

from genomz.model import Activity, Codel, Component, Field, Task, Throw
from genomz.runtime.activity import MAX_TRANSITIONS_PER_CYCLE, ActivityInstance, exception_reply
from genomz.runtime.codels import CodelCaller, IdsStore


def instance_of(*codels: Codel, outputs=None, locals=None) -> ActivityInstance:
    """An instance of activity ``A`` of a component with one task, its codels ready to call."""
    act = Activity("A", task="t", codels=codels, outputs=outputs or {}, locals=locals or {})
    comp = Component(name="c", tasks=[Task("t", period_s=0.01)], services=[act])
    ids = IdsStore(comp)
    callers = {st: CodelCaller(cd, ids, {}, clock=None, label=f"c: A {st}") for cd in codels for st in cd.states}
    return ActivityInstance(1, act, {}, callers, lambda t: exception_reply(f"c::{t.name}", **t.detail),
                            now_s=0.0, outputs=comp.outputs_of(act))


def test_a_state_yielded_without_pause_runs_in_the_same_period_and_ether_ends_with_the_outputs():
    ran = []

    def first(output):
        ran.append("start")
        return "second"

    def second(output):
        ran.append("second")
        output.n = 7
        return "ether"
    inst = instance_of(Codel(first, yields=["second"], writes=["output.n"]),
                       Codel(second, states=["second"], yields=["ether"], writes=["output.n"]),
                       outputs={"n": Field(int, 0)})
    assert inst.step(0.0) is True
    assert ran == ["start", "second"]
    assert inst.reply == {"status": "done", "output": {"n": 7}} and inst.status == "done"
    assert inst.finished.is_set()


def test_pause_stops_the_period_and_resumes_at_the_named_state_next_period():
    ran = []

    def start():
        ran.append("start")
        return "pause::main"

    def main():
        ran.append("main")
        return "ether" if len(ran) == 3 else "pause::main"
    inst = instance_of(Codel(start, yields=["pause::main"]), Codel(main, states=["main"], yields=["pause::main", "ether"]))
    assert inst.step(0.0) is False and inst.state == "main" and inst.status == "running"
    assert inst.step(0.01) is False and ran == ["start", "main"]
    assert inst.step(0.02) is True and ran == ["start", "main", "main"]
    assert inst.status_reply(0.03) == {"status": "done", "output": {}, "id": 1}


def test_an_interrupt_runs_the_stop_state_and_ends_interrupted_by_whom():
    stopped = []
    inst = instance_of(Codel(lambda: "pause::start", yields=["pause::start"]),
                       Codel(lambda: stopped.append(True) or "ether", states=["stop"], yields=["ether"]))
    assert inst.step(0.0) is False
    inst.interrupt("GotoPosition")
    inst.interrupt("Stop")  # the first interrupter is the one reported
    assert inst.step(0.01) is True
    assert stopped == [True]
    assert inst.reply == exception_reply("genomz::interrupted", by="GotoPosition") and inst.status == "error"


def test_an_interrupted_activity_without_stop_state_ends_at_once():
    calls = []
    inst = instance_of(Codel(lambda: calls.append(1) or "pause::start", yields=["pause::start"]))
    inst.step(0.0)
    inst.interrupt("kill")
    assert inst.step(0.01) is True and calls == [1]
    assert inst.reply["exception"] == {"name": "genomz::interrupted", "detail": {"by": "kill"}}


def test_an_activity_interrupted_before_its_first_step_runs_no_codel():
    calls = []
    inst = instance_of(Codel(lambda: calls.append(1) or "ether", yields=["ether"]),
                       Codel(lambda: calls.append(2) or "ether", states=["stop"], yields=["ether"]))
    inst.interrupt("Stop")
    assert inst.step(0.0) is True and calls == []
    assert inst.reply["exception"]["name"] == "genomz::interrupted"


def test_a_throw_ends_the_activity_with_the_qualified_exception():
    def fail():
        raise Throw("too_far", distance=3.0)
    inst = instance_of(Codel(fail, yields=["ether"]))
    assert inst.step(0.0) is True
    assert inst.reply == exception_reply("c::too_far", distance=3.0)


def test_a_codel_bug_or_an_undeclared_yield_ends_with_codel_error_naming_the_codel():
    def broken():
        raise ZeroDivisionError("division by zero")

    def wanders():
        return "elsewhere"
    bug, stray = instance_of(Codel(broken, yields=["ether"])), instance_of(Codel(wanders, yields=["ether"]))
    assert bug.step(0.0) and stray.step(0.0)
    assert bug.reply["exception"] == {"name": "genomz::codel_error",
                                      "detail": {"codel": "broken", "what": "ZeroDivisionError: division by zero"}}
    assert stray.reply["exception"]["name"] == "genomz::codel_error"
    assert "yielded 'elsewhere'" in stray.reply["exception"]["detail"]["what"]


def test_a_chain_that_never_pauses_is_cut_after_the_transition_bound():
    calls = []
    inst = instance_of(Codel(lambda: calls.append(1) or "start", yields=["start", "ether"]))
    assert inst.step(0.0) is True
    assert len(calls) == MAX_TRANSITIONS_PER_CYCLE
    assert "transitions without a pause" in inst.reply["exception"]["detail"]["what"]


def test_outputs_that_break_their_type_end_with_codel_error():
    def bad(output):
        output.n = "seven"
        return "ether"
    inst = instance_of(Codel(bad, yields=["ether"], writes=["output.n"]), outputs={"n": Field(int, 0)})
    assert inst.step(0.0) is True
    assert inst.reply["exception"]["name"] == "genomz::codel_error"


def test_locals_persist_from_one_period_to_the_next():
    def count(local):
        local.k += 1
        return "ether" if local.k == 3 else "pause::start"
    inst = instance_of(Codel(count, yields=["pause::start", "ether"], reads=["local.k"], writes=["local.k"]),
                       locals={"k": Field(int, 0)})
    periods = 1
    while not inst.step(periods * 0.01):
        periods += 1
    assert periods == 3 and inst.local["k"] == 3


def test_status_reply_while_running_gives_state_and_time_since_start():
    inst = instance_of(Codel(lambda: "pause::start", yields=["pause::start"]))
    assert inst.status_reply(0.5) == {"status": "sent", "id": 1, "state": "start", "elapsed_s": 0.5}
    inst.step(1.0)
    assert inst.status_reply(1.25) == {"status": "running", "id": 1, "state": "start", "elapsed_s": 0.25}


def test_ready_waits_for_every_interrupted_activity_to_end():
    inst, other = (instance_of(Codel(lambda: "ether", yields=["ether"])) for _ in range(2))
    inst.waiting_for = {other}
    assert not inst.ready()
    other.end_unstarted(exception_reply("genomz::interrupted", by="A"))
    assert inst.ready()
