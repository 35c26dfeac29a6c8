"""Every interface type: validation (with the field path and reason), defaults, JSON Schema."""

import math

import numpy as np
import pytest

from genomz.types import (
    REQUIRED, Array, Bool, Enum, Field, Float, Int, Opaque, Optional, Str, Struct, ValidationError,
    as_type, decode, encode,
)
from genomz.packing import max_packed_bytes


def refused(t, value) -> ValidationError:
    with pytest.raises(ValidationError) as e:
        t.validate(value, "x")
    return e.value


def test_float_accepts_numbers_and_refuses_the_rest():
    assert Float().validate(2) == 2.0 and isinstance(Float().validate(2), float)
    assert Float().validate(np.float32(0.5)) == 0.5
    assert "expected a number" in refused(Float(), "1").reason
    assert "expected a number" in refused(Float(), True).reason
    assert "finite" in refused(Float(), math.nan).reason
    assert "finite" in refused(Float(), math.inf).reason
    assert math.isnan(Float(allow_nan=True).validate(math.nan))
    assert "minimum" in refused(Float(minimum=0.0), -1.0).reason
    assert "maximum" in refused(Float(maximum=1.0), 2.0).reason
    assert Float(minimum=0, maximum=1).schema() == {"type": "number", "minimum": 0, "maximum": 1}


def test_int_refuses_fractions_bools_and_overflow():
    assert Int().validate(3.0) == 3
    assert Int().validate(np.int64(7)) == 7
    assert "integer" in refused(Int(), 3.5).reason
    assert "bool" in refused(Int(), False).reason
    assert "64 bits" in refused(Int(), 2**70).reason
    assert Int(minimum=1).schema() == {"type": "integer", "minimum": 1}


def test_bool_str_enum():
    assert Bool().validate(True) is True
    assert "true or false" in refused(Bool(), 1).reason
    assert Str().validate("a") == "a"
    assert "string" in refused(Str(), 1).reason
    assert "longer" in refused(Str(max_length=2), "abc").reason
    e = Enum("slow", "fast")
    assert e.validate("fast") == "fast"
    assert "one of slow, fast" in refused(e, "medium").reason
    assert e.schema() == {"type": "string", "enum": ["slow", "fast"]}
    assert e.default() == "slow"


def test_arrays_fixed_and_variable():
    fixed = Array(float, size=3)
    assert fixed.validate(np.array([1, 2, 3])) == [1.0, 2.0, 3.0]
    assert "expected 3 elements" in refused(fixed, [1, 2]).reason
    err = refused(fixed, [1, "a", 3])
    assert err.path == "x[1]" and "number" in err.reason
    assert "array" in refused(fixed, "abc").reason
    assert fixed.default() == [0.0, 0.0, 0.0]
    assert fixed.schema() == {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
    var = Array(int, max_size=2)
    assert var.validate([]) == []
    assert "at most 2" in refused(var, [1, 2, 3]).reason
    assert var.schema()["maxItems"] == 2 and "minItems" not in var.schema()


def test_struct_names_the_field_and_fills_defaults():
    pose = Struct(x=Field(float, doc="m"), y=Field(float, 0.5), tags=Field(Array(str), []))
    assert pose.validate({"x": 1}) == {"x": 1.0, "y": 0.5, "tags": []}
    missing = refused(pose, {"y": 1.0})
    assert missing.path == "x.x" and "missing" in missing.reason
    extra = refused(pose, {"x": 1, "z": 2})
    assert extra.path == "x.z" and "unknown field" in extra.reason
    assert "struct" in refused(pose, [1, 2]).reason
    schema = pose.schema()
    assert schema["required"] == ["x"] and schema["additionalProperties"] is False
    assert schema["properties"]["x"]["description"] == "m"
    assert schema["properties"]["y"]["default"] == 0.5


def test_nested_paths():
    t = Struct(pose=Struct(q=Array(float, size=2)))
    err = refused(t, {"pose": {"q": [0.0, None]}})
    assert err.path == "x.pose.q[1]"
    assert str(err).startswith("x.pose.q[1]: ")


def test_optional():
    t = Optional(float)
    assert t.validate(None) is None and t.validate(1) == 1.0
    assert "number" in refused(t, "a").reason
    assert t.schema() == {"anyOf": [{"type": "number"}, {"type": "null"}]}


def test_shorthands_and_bad_declarations():
    assert as_type(float) == Float() and as_type(int) == Int() and as_type(bool) == Bool()
    assert isinstance(as_type({"a": float}), Struct)
    with pytest.raises(TypeError):
        as_type(list)
    with pytest.raises(ValidationError):
        Field(float, "not a number")
    assert Field(float).default is REQUIRED


def test_messagepack_round_trip_and_garbage():
    value = Struct(q=Array(float, size=2), name=str).validate({"q": np.array([1.5, -2.0]), "name": "é"})
    assert decode(encode(value)) == value
    with pytest.raises(ValueError, match="not MessagePack"):
        decode(b"\xc1\xff\x00")


def test_defaults_are_fresh_copies_at_every_use():
    t = Struct(tags=Field(Array(str), []), pose=Field(Struct(q=Array(float, size=2)), {"q": [1.0, 2.0]}))
    first = t.validate({})
    first["tags"].append("a")
    first["pose"]["q"][0] = 9.0
    assert t.validate({}) == {"tags": [], "pose": {"q": [1.0, 2.0]}}
    fresh = t.fresh_default()
    fresh["pose"]["q"].append(3.0)
    assert t.fresh_default() == {"tags": [], "pose": {"q": [1.0, 2.0]}} == t.default()


def test_struct_refusals_name_an_unknown_field_first_and_paths_nest_through_arrays():
    t = Struct(a=float, b=Struct(c=int))
    assert refused(t, {"a": "bad", "z": 1}).path == "x.z"
    assert refused(t, {"[0]": 1}).path == "x.[0]"  # a key, joined as one
    assert refused(t, {"a": 1.0}).path == "x.b"
    assert refused(Array(Struct(a=float)), [{"a": 1}, {"a": "no"}]).path == "x[1].a"
    assert refused(Optional(Struct(a=float)), {"z": 1}).path == "x.z"


def test_max_packed_bytes_bounds_the_largest_values_and_is_none_when_unbounded():
    t = Struct(q=Array(float, size=6), n=int, ok=bool, mode=Enum("IDLE", "WRITING"),
               name=Str(max_length=8), tags=Array(Str(max_length=3), max_size=4), maybe=Optional(float))
    largest = {"q": [-1.7976931348623157e308] * 6, "n": -(2 ** 63), "ok": True, "mode": "WRITING",
               "name": "\U0001F600" * 8, "tags": ["\u00e9\u00e9\u00e9"] * 4, "maybe": 1e300}
    assert len(encode(t.validate(largest))) <= max_packed_bytes(t)
    assert max_packed_bytes(t) < 2 * len(encode(t.validate(largest)))  # a bound, not a guess
    for unbounded in (Str(), Array(float), Struct(a=float, b=Array(int)), Optional(Str()), Opaque()):
        assert max_packed_bytes(unbounded) is None
