"""Codel views: a codel reads and writes exactly what it declared, ids writes are validated."""

import pytest

from genomz.model import Codel, Component, Field, Function
from genomz.runtime.codels import CodelCaller, IdsStore
from genomz.types import Array, Float, ValidationError


def caller_of(fn, reads=(), writes=()):
    codel = Codel(fn, reads=reads, writes=writes)
    comp = Component(name="c", ids={"gain": Field(Float(minimum=0.0), 1.0), "hidden": Field(float, 0.0)},
                     services=[Function("F", inputs={"x": float, "y": float}, outputs={"out": Array(float)},
                                        codel=codel)])
    ids = IdsStore(comp)
    return CodelCaller(codel, ids, {}, clock=None, label="c: F"), ids


def test_a_codel_reads_its_declared_inputs_and_writes_its_declared_outputs():
    def f(input, output, ids):
        output.out = [input.x * ids.gain]
        ids.gain = 2.0
    caller, ids = caller_of(f, reads=["input.x", "ids.gain"], writes=["output.out", "ids.gain"])
    output = {"out": []}
    caller.call({"x": 3.0, "y": 4.0}, output)
    assert output == {"out": [3.0]} and ids.values["gain"] == 2.0


@pytest.mark.parametrize("body,error", [
    (lambda input, output, ids: input.y, "c: F: codel f input does not declare 'y'"),
    (lambda input, output, ids: ids.hidden, "c: F: codel f ids does not declare 'hidden'"),
    (lambda input, output, ids: setattr(input, "x", 1.0), "does not declare writing 'x'"),
    (lambda input, output, ids: setattr(output, "other", 1.0), "does not declare writing 'other'"),
])
def test_an_undeclared_name_raises_attribute_error_naming_the_codel(body, error):
    def f(input, output, ids):
        body(input, output, ids)
    caller, _ = caller_of(f, reads=["input.x", "ids.gain"], writes=["output.out", "ids.gain"])
    with pytest.raises(AttributeError, match=error):
        caller.call({"x": 3.0, "y": 4.0}, {"out": []})


def test_an_ids_write_is_validated_and_refused_values_are_not_stored():
    def f(ids):
        ids.gain = -1.0
    caller, ids = caller_of(f, writes=["ids.gain"])
    with pytest.raises(ValidationError) as e:
        caller.call()
    assert e.value.path == "ids.gain" and "minimum" in e.value.reason
    assert ids.values["gain"] == 1.0
