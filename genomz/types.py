"""Interface types: what travels on ports and in requests.

A type validates a Python value into its wire form (plain lists, dicts, floats, ints, bools,
strings, ``None``), which MessagePack encodes, and describes itself as JSON Schema. Validation
errors name the offending field with a dotted path (``pose.x``, ``q[3]``) and the reason.

Each type compiles its check once, on first use, into a closure over its bounds and over its
members' own checks: a request or a port write then runs those closures and never walks the
declaration again.

Declarations may use the Python builtins ``float``, ``int``, ``bool`` and ``str`` as
shorthands; :func:`as_type` turns them (and nested dicts, which become structs) into types.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, Mapping, Sequence

import msgpack

from genomz.excerpt import excerpt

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


class _FieldError(ValidationError):
    """A struct's refusal of one of its own fields (unknown or missing): ``path`` is the key."""


def _rerooted(base: str, e: ValidationError) -> ValidationError:
    """``e`` from a compiled check, at ``base``: a struct's own field error joins its key with a
    dot whatever the key holds (``""`` and ``"[0]"`` are keys too), any other nests."""
    if isinstance(e, _FieldError):
        return ValidationError(_join(base, e.path), e.reason)
    return _nested(base, e)


def _nested(base: str, e: ValidationError) -> ValidationError:
    """``e`` raised by a member validated with an empty path, re-rooted at ``base``.

    Containers validate their members with an empty path and build the full path only when
    something is refused: formatting a path per element would cost more than the check."""
    child = e.path
    path = base + child if child.startswith("[") else (_join(base, child) if child else base)
    return ValidationError(path, e.reason)


def _within(value: Any, minimum: Any, maximum: Any) -> Any:
    if minimum is not None and value < minimum:
        raise ValidationError("", f"{value} is below the minimum {minimum}")
    if maximum is not None and value > maximum:
        raise ValidationError("", f"{value} is above the maximum {maximum}")
    return value


def _bounded_schema(kind: str, minimum: Any, maximum: Any) -> dict:
    s: dict = {"type": kind}
    if minimum is not None:
        s["minimum"] = minimum
    if maximum is not None:
        s["maximum"] = maximum
    return s


Check = Callable[[Any], Any]
"""A compiled check: a value's wire form, or :class:`ValidationError` with a path relative to it."""


class Type:
    """Base of all interface types."""

    def validate(self, value: Any, path: str = "") -> Any:
        """Return ``value`` in wire form, or raise :class:`ValidationError`."""
        try:
            return self._check(value)
        except ValidationError as e:
            raise _rerooted(path, e) from None

    @cached_property
    def _check(self) -> Check:
        return self._compile()

    def _compile(self) -> Check:
        """This type's check, built once."""
        raise NotImplementedError

    def default(self) -> Any:
        """The value a fresh field of this type holds."""
        raise NotImplementedError

    @cached_property
    def fresh_default(self) -> Callable[[], Any]:
        """A function returning a new copy of :meth:`default` at each call (built once)."""
        return _copier(self.default())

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

    def _compile(self) -> Check:
        minimum, maximum, allow_nan = self.minimum, self.maximum, self.allow_nan
        bounded = minimum is not None or maximum is not None
        isfinite = math.isfinite

        def check(value: Any) -> float:
            if type(value) is not float:
                value = _as_float(value)
            if not isfinite(value):
                if not allow_nan:
                    raise ValidationError("", f"expected a finite number, got {value}")
                return value
            return _within(value, minimum, maximum) if bounded else value
        return check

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

    def _compile(self) -> Check:
        minimum, maximum = self.minimum, self.maximum
        bounded = minimum is not None or maximum is not None

        def check(value: Any) -> int:
            if type(value) is not int:
                value = _as_int(value)
            if not _INT_MIN <= value < _INT_END:
                raise ValidationError("", f"{value} does not fit in 64 bits")
            return _within(value, minimum, maximum) if bounded else value
        return check

    def default(self) -> int:
        return self.minimum if self.minimum is not None and self.minimum > 0 else 0

    def schema(self) -> dict:
        return _bounded_schema("integer", self.minimum, self.maximum)

    def describe(self) -> str:
        return "int"


@dataclass(frozen=True)
class Bool(Type):
    def _compile(self) -> Check:
        def check(value: Any) -> bool:
            if not isinstance(value, bool):
                if type(value).__name__ == "bool_":  # numpy.bool_
                    return bool(value)
                raise ValidationError("", f"expected true or false, got {_kind(value)}")
            return value
        return check

    def default(self) -> bool:
        return False

    def schema(self) -> dict:
        return {"type": "boolean"}

    def describe(self) -> str:
        return "bool"


@dataclass(frozen=True)
class Str(Type):
    max_length: int | None = None

    def _compile(self) -> Check:
        max_length = self.max_length

        def check(value: Any) -> str:
            if not isinstance(value, str):
                raise ValidationError("", f"expected a string, got {_kind(value)}")
            if max_length is not None and len(value) > max_length:
                raise ValidationError("", f"longer than {max_length} characters")
            return value
        return check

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

    def _compile(self) -> Check:
        values = self.values

        def check(value: Any) -> str:
            if value not in values:
                raise ValidationError("", f"expected one of {', '.join(values)}, got {_shown(value)}")
            return value
        return check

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

    def _compile(self) -> Check:
        size, max_size = self.size, self.max_size
        plain_floats = self.item == Float()
        item = self.item._check
        isfinite = math.isfinite

        def check(value: Any) -> list:
            if type(value) is not list and type(value) is not tuple:
                value = _as_sequence(value)
            if size is not None and len(value) != size:
                raise ValidationError("", f"expected {size} elements, got {len(value)}")
            if max_size is not None and len(value) > max_size:
                raise ValidationError("", f"expected at most {max_size} elements, got {len(value)}")
            if plain_floats and set(map(type, value)) <= _FLOAT_TYPE and isfinite(sum(value)):
                return list(value)  # fast path: finite floats (a non-finite sum falls through to the checks)
            out = []
            for i, v in enumerate(value):
                try:
                    out.append(item(v))
                except ValidationError as e:
                    raise _nested(f"[{i}]", e) from None
            return out
        return check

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
        return self.type.default() if self.required else _copier(self.default)()


@dataclass(frozen=True)
class Struct(Type):
    """Named fields in declaration order; travels as a map. Extra fields are refused."""

    fields: Mapping[str, Field]

    def __init__(self, fields: Mapping[str, Any] | None = None, **kw: Any):
        merged = dict(fields or {}, **kw)
        object.__setattr__(self, "fields", {n: _as_field(f) for n, f in merged.items()})

    def _compile(self) -> Check:
        names = ", ".join(self.fields)
        known = frozenset(self.fields)
        members = [(name, f.type._check, None if f.required else _copier(f.default), f.type.describe())
                   for name, f in self.fields.items()]

        def check(value: Any) -> dict:
            if type(value) is not dict and not isinstance(value, Mapping):
                raise ValidationError("", f"expected a struct {{{names}}}, got {_kind(value)}")
            if not known.issuperset(value):
                extra = next(k for k in value if k not in known)
                raise _FieldError(excerpt(str(extra)), f"unknown field (known: {names or 'none'})")
            out = {}
            for name, check_member, fresh_default, described in members:
                if name in value:
                    try:
                        out[name] = check_member(value[name])
                    except ValidationError as e:
                        raise _nested(name, e) from None
                elif fresh_default is None:
                    raise _FieldError(name, f"missing (expected {described})")
                else:
                    out[name] = fresh_default()
            return out
        return check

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

    def _compile(self) -> Check:
        item = self.item._check
        return lambda value: None if value is None else item(value)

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

    def _compile(self) -> Check:
        return lambda value: value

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


def _copier(v: Any) -> Callable[[], Any]:
    """A function returning a new copy of ``v`` (its lists and dicts copied, all the way down) at
    each call, the walk of ``v``'s shape done once."""
    if isinstance(v, list):
        if any(isinstance(x, (list, dict)) for x in v):
            items = [_copier(x) for x in v]
            return lambda: [copy() for copy in items]
        return lambda: list(v)  # flat: a shallow copy is a full one
    if isinstance(v, dict):
        nested = [(k, _copier(x)) for k, x in v.items() if isinstance(x, (list, dict))]

        def copy_dict() -> dict:
            out = dict(v)  # every key, in order: the nested values are replaced by copies below
            for k, copy in nested:
                out[k] = copy()
            return out
        return copy_dict
    return lambda: v


_INT_MIN, _INT_END = -(2**63), 2**64
"""MessagePack integers: signed or unsigned 64 bits."""
_FLOAT_TYPE = {float}


def _as_float(value: Any) -> float:
    """A value that is not exactly a float as one, or the refusal."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        raise ValidationError("", f"expected a number, got {_kind(value)}")
    if not isinstance(value, (int, float)):
        if hasattr(value, "__float__") and not isinstance(value, (str, bytes)):
            value = float(value)  # numpy scalars
        else:
            raise ValidationError("", f"expected a number, got {_kind(value)}")
    return float(value)


def _as_int(value: Any) -> int:
    """A value that is not exactly an int as one, or the refusal."""
    if isinstance(value, bool):
        raise ValidationError("", "expected an integer, got a bool")
    if isinstance(value, float):
        if not value.is_integer():
            raise ValidationError("", f"expected an integer, got {value}")
        return int(value)
    if isinstance(value, int):
        return value
    if hasattr(value, "__index__"):
        return int(value.__index__())  # numpy integers
    raise ValidationError("", f"expected an integer, got {_kind(value)}")


def _as_sequence(value: Any) -> Sequence:
    """A value that is not a list or tuple as a sequence (numpy arrays), or the refusal."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()  # numpy arrays
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise ValidationError("", f"expected an array, got {_kind(value)}")
    return value


def _shown(value: Any) -> str:
    """A refused value in a reason: a string quoted, anything else as it prints; an excerpt
    either way, so that a reason never repeats a large value."""
    return repr(excerpt(value)) if isinstance(value, str) else excerpt(value)


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"a bool ({v})"
    if isinstance(v, (int, float)):
        return f"a number ({v})"
    if isinstance(v, str):
        return f"a string ({_shown(v)})"
    if isinstance(v, Mapping):
        return "a struct"
    if isinstance(v, Sequence):
        return "an array"
    return type(v).__name__


_packers = threading.local()
"""One MessagePack packer per thread, made once: ``packb`` would build one per value."""


def encode(value: Any) -> bytes:
    """MessagePack bytes of a wire-form value."""
    try:
        pack = _packers.pack
    except AttributeError:
        pack = _packers.pack = msgpack.Packer(use_bin_type=True).pack
    return pack(value)


def decode(data: bytes) -> Any:
    """The wire-form value of MessagePack bytes; raises ``ValueError`` on garbage."""
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception as e:  # msgpack raises several unrelated exception types
        raise ValueError(f"payload is not MessagePack: {e}") from e


def fields_of(value_type: Type) -> Mapping[str, Field]:
    """The fields of a struct type (empty for any other type)."""
    return value_type.fields if isinstance(value_type, Struct) else {}
