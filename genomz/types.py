"""Interface types: what travels on ports and in requests.

A type validates a Python value into its wire form (plain lists, dicts, floats, ints, bools,
strings, ``None``), which MessagePack encodes, and describes itself as JSON Schema. Validation
errors name the offending field with a dotted path (``pose.x``, ``q[3]``) and the reason.

Declarations may use the Python builtins ``float``, ``int``, ``bool`` and ``str`` as
shorthands; :func:`as_type` turns them (and nested dicts, which become structs) into types.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import msgpack

__all__ = [
    "Type", "Float", "Int", "Bool", "Str", "Enum", "Array", "Struct", "Field", "Optional", "Opaque",
    "contains_opaque",
    "ValidationError", "as_type", "encode", "decode", "REQUIRED",
]


class ValidationError(ValueError):
    """A value does not fit its type. ``path`` is the dotted field path, ``reason`` why."""

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(f"{path or 'value'}: {reason}")


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()
"""Marks a struct field or service input that has no default."""


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _nested(base: str, e: ValidationError) -> ValidationError:
    """``e`` raised by a member validated with an empty path, re-rooted at ``base``.

    Containers validate their members with an empty path and build the full path only when
    something is refused: formatting a path per element would cost more than the check."""
    child = e.path
    path = base + child if child.startswith("[") else (_join(base, child) if child else base)
    return ValidationError(path, e.reason)


def _within(value: Any, minimum: Any, maximum: Any, path: str) -> Any:
    if minimum is not None and value < minimum:
        raise ValidationError(path, f"{value} is below the minimum {minimum}")
    if maximum is not None and value > maximum:
        raise ValidationError(path, f"{value} is above the maximum {maximum}")
    return value


def _bounded_schema(kind: str, minimum: Any, maximum: Any) -> dict:
    s: dict = {"type": kind}
    if minimum is not None:
        s["minimum"] = minimum
    if maximum is not None:
        s["maximum"] = maximum
    return s


class Type:
    """Base of all interface types."""

    def validate(self, value: Any, path: str = "") -> Any:
        """Return ``value`` in wire form, or raise :class:`ValidationError`."""
        raise NotImplementedError

    def default(self) -> Any:
        """The value a fresh field of this type holds."""
        raise NotImplementedError

    def schema(self) -> dict:
        """This type as a JSON Schema (draft 2020-12) fragment."""
        raise NotImplementedError

    def describe(self) -> str:
        """A short human-readable name, such as ``float[6]``."""
        raise NotImplementedError


@dataclass(frozen=True)
class Float(Type):
    """A 64-bit float; NaN and infinities are refused unless ``allow_nan``."""

    minimum: float | None = None
    maximum: float | None = None
    allow_nan: bool = False

    def validate(self, value: Any, path: str = "") -> float:
        if isinstance(value, bool) or type(value).__name__ == "bool_":
            raise ValidationError(path, f"expected a number, got {_kind(value)}")
        if not isinstance(value, (int, float)):
            if hasattr(value, "__float__") and not isinstance(value, (str, bytes)):
                value = float(value)  # numpy scalars
            else:
                raise ValidationError(path, f"expected a number, got {_kind(value)}")
        value = float(value)
        if not math.isfinite(value):
            if not self.allow_nan:
                raise ValidationError(path, f"expected a finite number, got {value}")
            return value
        return _within(value, self.minimum, self.maximum, path)

    def default(self) -> float:
        if self.minimum is not None and self.minimum > 0:
            return float(self.minimum)
        return 0.0

    def schema(self) -> dict:
        return _bounded_schema("number", self.minimum, self.maximum)

    def describe(self) -> str:
        return "float"


@dataclass(frozen=True)
class Int(Type):
    """A signed integer (MessagePack carries up to 64 bits)."""

    minimum: int | None = None
    maximum: int | None = None

    def validate(self, value: Any, path: str = "") -> int:
        if isinstance(value, bool):
            raise ValidationError(path, "expected an integer, got a bool")
        if isinstance(value, float):
            if not value.is_integer():
                raise ValidationError(path, f"expected an integer, got {value}")
            value = int(value)
        elif not isinstance(value, int):
            if hasattr(value, "__index__"):
                value = int(value.__index__())  # numpy integers
            else:
                raise ValidationError(path, f"expected an integer, got {_kind(value)}")
        if not -(2**63) <= value < 2**64:
            raise ValidationError(path, f"{value} does not fit in 64 bits")
        return _within(value, self.minimum, self.maximum, path)

    def default(self) -> int:
        return self.minimum if self.minimum is not None and self.minimum > 0 else 0

    def schema(self) -> dict:
        return _bounded_schema("integer", self.minimum, self.maximum)

    def describe(self) -> str:
        return "int"


@dataclass(frozen=True)
class Bool(Type):
    def validate(self, value: Any, path: str = "") -> bool:
        if not isinstance(value, bool):
            if type(value).__name__ == "bool_":  # numpy.bool_
                return bool(value)
            raise ValidationError(path, f"expected true or false, got {_kind(value)}")
        return value

    def default(self) -> bool:
        return False

    def schema(self) -> dict:
        return {"type": "boolean"}

    def describe(self) -> str:
        return "bool"


@dataclass(frozen=True)
class Str(Type):
    max_length: int | None = None

    def validate(self, value: Any, path: str = "") -> str:
        if not isinstance(value, str):
            raise ValidationError(path, f"expected a string, got {_kind(value)}")
        if self.max_length is not None and len(value) > self.max_length:
            raise ValidationError(path, f"longer than {self.max_length} characters")
        return value

    def default(self) -> str:
        return ""

    def schema(self) -> dict:
        s: dict = {"type": "string"}
        if self.max_length is not None:
            s["maxLength"] = self.max_length
        return s

    def describe(self) -> str:
        return "str"


@dataclass(frozen=True)
class Enum(Type):
    """One of a fixed set of names; travels as the name (a string)."""

    values: tuple[str, ...]

    def __init__(self, *values: str):
        if not values:
            raise ValueError("an enum needs at least one value")
        object.__setattr__(self, "values", tuple(values))

    def validate(self, value: Any, path: str = "") -> str:
        if value not in self.values:
            raise ValidationError(path, f"expected one of {', '.join(self.values)}, got {value!r}")
        return value

    def default(self) -> str:
        return self.values[0]

    def schema(self) -> dict:
        return {"type": "string", "enum": list(self.values)}

    def describe(self) -> str:
        return "enum{" + "|".join(self.values) + "}"


@dataclass(frozen=True)
class Array(Type):
    """A sequence of ``item``: fixed length when ``size`` is set, else up to ``max_size``."""

    item: Type
    size: int | None = None
    max_size: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "item", as_type(self.item))
        object.__setattr__(self, "_plain_floats", self.item == Float())

    def validate(self, value: Any, path: str = "") -> list:
        if type(value) not in (list, tuple):
            if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
                value = value.tolist()  # numpy arrays
            if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
                raise ValidationError(path, f"expected an array, got {_kind(value)}")
        if self.size is not None and len(value) != self.size:
            raise ValidationError(path, f"expected {self.size} elements, got {len(value)}")
        if self.max_size is not None and len(value) > self.max_size:
            raise ValidationError(path, f"expected at most {self.max_size} elements, got {len(value)}")
        if self._plain_floats and all(type(v) is float for v in value) and math.isfinite(sum(value)):
            return list(value)  # fast path: finite floats (a non-finite sum falls through to the checks)
        out = []
        validate = self.item.validate
        for i, v in enumerate(value):
            try:
                out.append(validate(v))
            except ValidationError as e:
                raise _nested(f"{path}[{i}]", e) from None
        return out

    def default(self) -> list:
        return [self.item.default() for _ in range(self.size or 0)]

    def schema(self) -> dict:
        s: dict = {"type": "array", "items": self.item.schema()}
        if self.size is not None:
            s["minItems"] = s["maxItems"] = self.size
        elif self.max_size is not None:
            s["maxItems"] = self.max_size
        return s

    def describe(self) -> str:
        n = "" if self.size is None else str(self.size)
        return f"{self.item.describe()}[{n}]"


@dataclass(frozen=True)
class Field:
    """A struct field or a service input/output: its type, default and doc."""

    type: Type
    default: Any = REQUIRED
    doc: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "type", as_type(self.type))
        if self.default is not REQUIRED:
            object.__setattr__(self, "default", self.type.validate(self.default, "default"))

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def initial(self) -> Any:
        """The default when there is one, else the type's own default."""
        return self.type.default() if self.required else _copy(self.default)


@dataclass(frozen=True)
class Struct(Type):
    """Named fields in declaration order; travels as a map. Extra fields are refused."""

    fields: Mapping[str, Field]

    def __init__(self, fields: Mapping[str, Any] | None = None, **kw: Any):
        merged = dict(fields or {}, **kw)
        object.__setattr__(self, "fields", {n: _as_field(f) for n, f in merged.items()})

    def validate(self, value: Any, path: str = "") -> dict:
        if type(value) is not dict and not isinstance(value, Mapping):
            raise ValidationError(path, f"expected a struct {{{', '.join(self.fields)}}}, got {_kind(value)}")
        extra = [k for k in value if k not in self.fields]
        if extra:
            raise ValidationError(_join(path, str(extra[0])), f"unknown field (known: {', '.join(self.fields) or 'none'})")
        out = {}
        for name, f in self.fields.items():
            if name in value:
                try:
                    out[name] = f.type.validate(value[name])
                except ValidationError as e:
                    raise _nested(_join(path, name), e) from None
            elif f.required:
                raise ValidationError(_join(path, name), f"missing (expected {f.type.describe()})")
            else:
                out[name] = _copy(f.default)
        return out

    def default(self) -> dict:
        return {n: f.initial() for n, f in self.fields.items()}

    def schema(self) -> dict:
        props = {}
        for n, f in self.fields.items():
            p = dict(f.type.schema())
            if f.doc:
                p["description"] = f.doc
            if not f.required:
                p["default"] = f.default
            props[n] = p
        return {
            "type": "object",
            "properties": props,
            "required": [n for n, f in self.fields.items() if f.required],
            "additionalProperties": False,
        }

    def describe(self) -> str:
        return "{" + ", ".join(f"{n}: {f.type.describe()}" for n, f in self.fields.items()) + "}"


@dataclass(frozen=True)
class Optional(Type):
    """A value of ``item``, or ``None``."""

    item: Type

    def __post_init__(self) -> None:
        object.__setattr__(self, "item", as_type(self.item))

    def validate(self, value: Any, path: str = "") -> Any:
        return None if value is None else self.item.validate(value, path)

    def default(self) -> None:
        return None

    def schema(self) -> dict:
        return {"anyOf": [self.item.schema(), {"type": "null"}]}

    def describe(self) -> str:
        return f"{self.item.describe()}?"


@dataclass(frozen=True)
class Opaque(Type):
    """A runtime-only Python object (a plan, a hardware handle), as GenoM's native types.

    It never travels: the load-time checks allow it in ids and activity locals only."""

    what: str = "object"

    def validate(self, value: Any, path: str = "") -> Any:
        return value

    def default(self) -> None:
        return None

    def schema(self) -> dict:
        return {"description": f"runtime-only {self.what}; never serialized"}

    def describe(self) -> str:
        return f"opaque<{self.what}>"


def contains_opaque(t: Type) -> bool:
    """True when a value of ``t`` could hold a runtime-only object."""
    if isinstance(t, Opaque):
        return True
    if isinstance(t, (Array, Optional)):
        return contains_opaque(t.item)
    if isinstance(t, Struct):
        return any(contains_opaque(f.type) for f in t.fields.values())
    return False


_BUILTINS: dict[Any, Type] = {float: Float(), int: Int(), bool: Bool(), str: Str()}


def as_type(t: Any) -> Type:
    """Turn a declaration shorthand (``float``, a dict of fields, a Type) into a Type."""
    if isinstance(t, Type):
        return t
    if isinstance(t, Mapping):
        return Struct(t)
    if isinstance(t, type) and t in _BUILTINS:
        return _BUILTINS[t]
    raise TypeError(f"not an interface type: {t!r}")


def _as_field(f: Any) -> Field:
    return f if isinstance(f, Field) else Field(as_type(f))


def _copy(v: Any) -> Any:
    if isinstance(v, list):
        return [_copy(x) for x in v]
    if isinstance(v, dict):
        return {k: _copy(x) for k, x in v.items()}
    return v


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"a bool ({v})"
    if isinstance(v, (int, float)):
        return f"a number ({v})"
    if isinstance(v, str):
        return f"a string ({v!r})"
    if isinstance(v, Mapping):
        return "a struct"
    if isinstance(v, Sequence):
        return "an array"
    return type(v).__name__


def encode(value: Any) -> bytes:
    """MessagePack bytes of a wire-form value."""
    return msgpack.packb(value, use_bin_type=True)


def decode(data: bytes) -> Any:
    """The wire-form value of MessagePack bytes; raises ``ValueError`` on garbage."""
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as e:  # msgpack raises several unrelated exception types
        raise ValueError(f"payload is not MessagePack: {e}") from e


def fields_of(value_type: Type) -> Mapping[str, Field]:
    """The fields of a struct type (empty for any other type)."""
    return value_type.fields if isinstance(value_type, Struct) else {}
