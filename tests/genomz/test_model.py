"""Load-time checks: each bad declaration is refused with a message naming the culprit."""

import ast
from pathlib import Path

import pytest

from genomz.model import (
    Activity, Attribute, Codel, Component, DeclarationError, ExceptionDecl, Field, Function, Port, Task,
)


def start(ids) -> str:
    return "pause::main"


def main(ids) -> str:
    return "ether"


def nothing() -> str:
    return "ether"


def comp(*services, tasks=(Task("t", period_s=0.01),), ports=(), exceptions=(), ids=None):
    return Component("c", ids=ids or {"x": Field(float, 0.0)}, tasks=tasks, ports=ports,
                     services=services, exceptions=exceptions)


def activity(*codels, name="A", task="t", **kw):
    return Activity(name, task=task, codels=codels, **kw)


GOOD = activity(Codel(start, yields=["pause::main"], reads=["ids.x"]),
                Codel(main, states=["main"], reads=["ids.x"]))


def refused(c: Component) -> str:
    with pytest.raises(DeclarationError) as e:
        c.check()
    return str(e.value)


def test_a_good_declaration_passes_and_has_standard_services_and_state_port():
    c = comp(GOOD).check()
    assert {"kill", "abort_activity", "connect_port"} <= {s.name for s in c.services}
    assert c.port("genom_state").direction == "out"
    assert len(c.interface()["digest"]) == 16


def test_undeclared_yield_target():
    msg = refused(comp(activity(Codel(start, yields=["pause::mian"], reads=["ids.x"]),
                                Codel(main, states=["main"], reads=["ids.x"]))))
    assert "codel start yields to undeclared state 'mian'" in msg


def test_state_that_cannot_reach_ether():
    def loop(ids) -> str:
        return "pause::main"
    msg = refused(comp(activity(Codel(start, yields=["pause::main", "ether"], reads=["ids.x"]),
                                Codel(loop, states=["main"], yields=["pause::main"], reads=["ids.x"]))))
    assert "activity A: state 'main' cannot reach 'ether'" in msg


def test_codel_parameter_naming_nothing():
    msg = refused(comp(activity(Codel(start, yields=["ether"], reads=["ids.y"]))))
    assert "parameter 'ids.y' names nothing (known ids: x)" in msg
    msg = refused(comp(activity(Codel(start, yields=["ether"], reads=["ids.x", "port.Nope"]))))
    assert "'port.Nope' names nothing" in msg
    msg = refused(comp(activity(Codel(start, yields=["ether"], reads=["ids.x", "input.speed"]))))
    assert "'input.speed' names nothing" in msg
    msg = refused(comp(activity(Codel(start, yields=["ether"], reads=["thing.x"]))))
    assert "parameter 'thing.x' must be one of" in msg


def test_function_signature_must_match_the_declared_namespaces():
    msg = refused(comp(activity(Codel(start, yields=["ether"]))))
    assert "function parameter 'ids' names nothing it declares" in msg
    msg = refused(comp(activity(Codel(nothing, reads=["ids.x"]))))
    assert "declares ids.* but the function has no parameter 'ids'" in msg


def test_writes_to_inputs_or_in_ports_are_refused():
    def w(input) -> str:
        return "ether"
    assert "input is read-only" in refused(comp(activity(Codel(w, writes=["input.v"]), inputs={"v": float})))

    def p(port) -> str:
        return "ether"
    msg = refused(comp(activity(Codel(p, writes=["port.In"])), ports=[Port.in_("In", float)]))
    assert "cannot write in port 'In'" in msg


def test_duplicate_names():
    assert "duplicate service name 'A'" in refused(comp(GOOD, GOOD))
    assert "duplicate port name 'P'" in refused(comp(ports=[Port.out("P", float), Port.out("P", int)]))
    assert "duplicate task name 't'" in refused(comp(tasks=[Task("t", 0.01), Task("t", 0.02)]))
    assert "duplicate service name 'kill'" in refused(comp(Function("kill")))
    msg = refused(comp(activity(Codel(start, yields=["ether"], reads=["ids.x"]),
                                Codel(main, states=["start"], reads=["ids.x"]))))
    assert "state 'start' has two codels, start and main" in msg


def test_interrupts_naming_unknown_services():
    assert "service F interrupts unknown service 'Nope'" in refused(comp(Function("F", interrupts=["Nope"])))


def test_activity_without_task_or_with_unknown_task():
    def bare():
        return Activity("A", task=None, codels=[Codel(nothing)])
    assert "activity A has no task" in refused(comp(bare()))
    assert "names unknown task 'u'" in refused(comp(activity(Codel(nothing), task="u")))


def test_activity_without_start_state():
    assert "no codel for state 'start'" in refused(comp(activity(Codel(main, states=["main"], reads=["ids.x"]))))


def test_throws_must_be_declared_and_attributes_name_ids_fields():
    assert "throws undeclared exception 'oops'" in refused(comp(Function("F", throws=["oops"])))
    comp(Function("F", throws=["oops"]), exceptions=[ExceptionDecl("oops")]).check()
    assert "names ids field 'y', which does not exist" in refused(comp(Attribute("S", sets=["y"])))


def test_bad_periods_and_names():
    assert "period_s must be > 0" in refused(comp(tasks=[Task("t", period_s=0)]))
    assert "must be a non-empty identifier" in refused(comp(Function("bad name")))


def test_opaque_values_stay_in_ids_and_locals():
    from genomz.types import Opaque

    def keep(local) -> str:
        return "ether"
    comp(activity(Codel(keep, writes=["local.plan"]), locals={"plan": Field(Opaque("plan"))}),
         ids={"handle": Field(Opaque("board handle"))}).check()
    assert "port P: an opaque value cannot travel" in refused(comp(ports=[Port.out("P", Opaque())]))
    assert "input 'p' is opaque" in refused(comp(Function("F", inputs={"p": Opaque()})))
    assert "output 'p' is opaque" in refused(comp(Function("F", outputs={"p": Opaque()})))


def test_task_phase_must_lie_within_its_period():
    assert "phase_s must be in [0, period_s)" in refused(comp(tasks=[Task("t", period_s=0.01, phase_s=0.01)]))
    assert "phase_s must be in [0, period_s)" in refused(comp(tasks=[Task("t", phase_s=0.005)]))
    comp(tasks=[Task("t", period_s=0.01, phase_s=0.005)]).check()


def test_the_checks_of_a_declaration_do_not_import_the_model_that_imports_them():
    import genomz._checks

    tree = ast.parse(Path(genomz._checks.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert "genomz.model" not in imported
