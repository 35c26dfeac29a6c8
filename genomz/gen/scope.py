"""Names and types of a specification: IDL scopes, constants, and the genomz type of each
IDL type.

Every declaration gets its full scoped name (``m1::e1``, ``c::ids::str``); a name is looked up
from the scope it is written in outwards, as IDL does. A name nothing declares is an error,
unless ``opaque_missing``: then it becomes an :class:`Unresolved` type (or an unknown constant)
and is listed in :attr:`Scope.unresolved`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from genomz.excerpt import excerpt
from genomz.gen import constants
from genomz.gen import tree as t
from genomz.gen.limits import MAX_NESTING
from genomz.types import Array, Bool, Enum, Field, Float, Int, Opaque, Optional, Str, Struct, Type, ValidationError

__all__ = ["Unresolved", "Scope", "INT_BOUNDS"]

INT_BOUNDS = {
    "short": (-2**15, 2**15 - 1), "unsigned short": (0, 2**16 - 1),
    "long": (-2**31, 2**31 - 1), "unsigned long": (0, 2**32 - 1),
    "long long": (-2**63, 2**63 - 1), "unsigned long long": (0, 2**64 - 1),
    "octet": (0, 255), "char": (-128, 127),
}
"""The range of each IDL integer type (genom3 maps them onto C's fixed-size integers)."""
MAX_ARRAY_ELEMENTS = 2**20
"""The largest fixed-size array genomz takes: every value of it is held, and sent, whole."""


@dataclass(frozen=True)
class Unresolved(Type):
    """A type named in a specification whose declaration was not found (its IDL file is
    missing): values pass unchecked, the name is kept."""

    name: str

    def _compile(self):
        return lambda value: value

    def default(self) -> Any:
        return None

    def schema(self) -> dict:
        return {"description": f"opaque {self.name}: its declaration was not found"}

    def describe(self) -> str:
        return f"opaque<{self.name}>"


class Scope:
    """Every named declaration of a specification, by full scoped name."""

    def __init__(self, opaque_missing: bool = False):
        self.opaque_missing = opaque_missing
        self.decls: dict[str, Any] = {}
        self.unresolved: list[str] = []
        self._types: dict[int, Type] = {}
        self._constants: dict[str, Any] = {}
        """The value of each constant evaluated, by full name."""
        self._evaluating: list[str] = []
        """The constants being evaluated, each through the next."""

    # -- declaring --
    def declare(self, scope: str, name: str, decl: Any) -> str:
        full = f"{scope}::{name}" if scope else name
        self.decls[full] = decl
        return full

    def declare_all(self, scope: str, statements: list[Any]) -> None:
        """Declare IDL statements (nested modules and structs included) under ``scope``."""
        for s in statements:
            if isinstance(s, list):
                self.declare_all(scope, s)
            elif isinstance(s, t.Module):
                self.declare_all(self.declare(scope, s.name, s), s.body)
            elif isinstance(s, (t.Typedef, t.Native, t.Const)):
                self.declare(scope, s.name, s)
                self.declare_nested(scope, s.type if not isinstance(s, t.Native) else None)
            elif isinstance(s, t.ExceptionD):
                inner = self.declare(scope, s.name, s)
                for m in s.members:
                    self.declare_nested(inner, m.type)
            elif isinstance(s, t.TypeStatement):
                self.declare_nested(scope, s.type)

    def declare_nested(self, scope: str, type_: Any) -> None:
        """Declare the structs, unions and enums a type spells out in place."""
        while isinstance(type_, (t.ArrayT, t.SequenceT, t.OptionalT)):
            type_ = type_.item
        if isinstance(type_, (t.StructT, t.UnionT)):
            type_.scope = self.declare(scope, type_.name, type_)
            for m in (type_.members if isinstance(type_, t.StructT) else type_.cases):
                self.declare_nested(type_.scope, m.type)
        elif isinstance(type_, t.EnumT):
            type_.scope = self.declare(scope, type_.name, type_)
            for v in type_.values:
                self.declare(scope, v, ("enumerator", v))
        elif isinstance(type_, t.ForwardT):
            full = f"{scope}::{type_.name}" if scope else type_.name
            self.decls.setdefault(full, type_)

    # -- looking up --
    def lookup(self, name: str, scope: str) -> tuple[str, Any] | None:
        """The declaration ``name`` means in ``scope``: (full name, declaration)."""
        if name.startswith("::"):
            found = self.decls.get(name[2:])
            return (name[2:], found) if found is not None else None
        parts = scope.split("::") if scope else []
        for n in range(len(parts), -1, -1):
            full = "::".join(parts[:n] + [name])
            if full in self.decls:
                return full, self.decls[full]
        return None

    def missing(self, name: str, pos: t.Pos, what: str) -> None:
        if not self.opaque_missing:
            raise t.GenError(pos, f"unknown {what} {name}")
        if name not in self.unresolved:
            self.unresolved.append(name)

    # -- constants --
    def value(self, expr: t.Expr, scope: str, pos: t.Pos | None = None) -> Any:
        """The value of a constant expression; None when it names something unresolved. An
        error without a position of its own is given ``pos``."""
        try:
            return self._value(expr, scope)
        except t.GenError as e:
            if e.pos is not None or pos is None:
                raise
            raise t.GenError(pos, e.message, e.status) from None

    def _value(self, expr: t.Expr, scope: str) -> Any:
        if isinstance(expr, str):
            return expr
        kind = expr[0]
        if kind in ("int", "float", "bool", "char"):
            return expr[1]
        if kind == "name":
            found = self.lookup(expr[1], scope)
            if found is None:
                self.missing(expr[1], expr[2], "constant")
                return None
            decl = found[1]
            if isinstance(decl, t.Const):
                return self._constant(found[0], decl)
            if isinstance(decl, tuple) and decl[0] == "enumerator":
                return decl[1]
            raise t.GenError(expr[2], f"{expr[1]} is not a constant")
        args = [self._value(a, scope) for a in expr[1:]]
        if any(a is None for a in args):
            return None
        return constants.apply(kind, args, expr)

    def _constant(self, full: str, decl: t.Const) -> Any:
        """The value of the constant ``full``, evaluated once: a constant defined through
        itself, or through more than :data:`~genomz.gen.limits.MAX_NESTING` others, is an error."""
        if full in self._constants:
            return self._constants[full]
        if full in self._evaluating:
            raise t.GenError(decl.pos, f"constant {full} is defined through itself")
        if len(self._evaluating) >= MAX_NESTING:
            raise t.GenError(decl.pos, f"constant {full} is defined through more than {MAX_NESTING} "
                             "other constants (the limit)", 2)
        self._evaluating.append(full)
        try:
            value = self.value(decl.value, full.rpartition("::")[0], decl.pos)
        finally:
            self._evaluating.pop()
        self._constants[full] = value
        return value

    def evaluate_constants(self) -> None:
        """Evaluate every constant declared, used or not (as genom3 does): an expression C
        has no value for is an error, wherever it is."""
        for full, decl in list(self.decls.items()):
            if isinstance(decl, t.Const):
                self._constant(full, decl)

    def size(self, expr: t.Expr | None, scope: str, pos: t.Pos | None = None) -> int | None:
        """A bound or an array size: a positive integer (None: it names something unresolved)."""
        if expr is None:
            return None
        v = self.value(expr, scope, pos)
        if v is None:
            return None
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise t.GenError(pos, f"size {excerpt(v)} is not a positive integer")
        return v

    # -- genomz types --
    def genomz_type(self, type_: Any, scope: str, pos: t.Pos | None = None) -> Type:
        """The genomz type an IDL type maps to (bounds included)."""
        if isinstance(type_, t.Base):
            if type_.kind in INT_BOUNDS:
                lo, hi = INT_BOUNDS[type_.kind]
                return Int(lo, hi)
            return {"float": Float(), "double": Float(), "boolean": Bool()}.get(type_.kind, Opaque(type_.kind))
        if isinstance(type_, t.StringT):
            bound = self.size(type_.bound, scope, pos)
            return Str(None if bound is None else bound - 1)
        if isinstance(type_, t.SequenceT):
            return Array(self.genomz_type(type_.item, scope, pos), max_size=self.size(type_.bound, scope, pos))
        if isinstance(type_, t.OptionalT):
            return Optional(self.genomz_type(type_.item, scope, pos))
        if isinstance(type_, t.ArrayT):
            return self._array(type_, scope, pos)
        if isinstance(type_, t.Named):
            return self._named(type_, scope)
        if isinstance(type_, (t.StructT, t.UnionT)):
            return self._struct(type_)
        if isinstance(type_, t.EnumT):
            return Enum(*type_.values)
        if isinstance(type_, t.ForwardT):
            return self._named(t.Named(type_.name, type_.pos), scope)
        return Opaque(type(type_).__name__)

    def _array(self, type_: t.ArrayT, scope: str, pos: t.Pos | None) -> Type:
        sizes = [self.size(dim, scope, pos) for dim in type_.dims]
        elements = math.prod(s for s in sizes if s is not None)
        if elements > MAX_ARRAY_ELEMENTS:
            raise t.GenError(pos, f"array of {elements} elements: genomz holds at most {MAX_ARRAY_ELEMENTS}")
        result = self.genomz_type(type_.item, scope, pos)
        for size in reversed(sizes):
            result = Array(result, size=size)
        return result

    def _named(self, named: t.Named, scope: str) -> Type:
        found = self.lookup(named.name, scope)
        if found is None:
            self.missing(named.name, named.pos, "type")
            return Unresolved(named.name)
        full, decl = found
        inner = full.rpartition("::")[0]
        if isinstance(decl, t.Typedef):
            return self.genomz_type(decl.type, inner, named.pos)
        if isinstance(decl, t.Native):
            return Opaque(full)
        if isinstance(decl, t.ExceptionD):
            return Struct({m.name: self.genomz_type(m.type, full, m.pos) for m in decl.members})
        if isinstance(decl, t.ForwardT):
            defined = self.decls.get(full)
            if isinstance(defined, t.ForwardT):
                return Opaque(full)
            return self.genomz_type(defined, inner, named.pos)
        if isinstance(decl, (t.StructT, t.UnionT, t.EnumT)):
            return self.genomz_type(decl, inner, named.pos)
        if isinstance(decl, Type):
            return decl
        raise t.GenError(named.pos, f"{named.name} is not a type")

    def _struct(self, s: t.StructT | t.UnionT) -> Type:
        cached = self._types.get(id(s))
        if cached is not None:
            return cached
        if isinstance(s, t.UnionT):
            result: Type = Struct({m.name: Field(Optional(self.genomz_type(m.type, s.scope, m.pos)), None)
                                   for m in s.cases})
        else:
            result = Struct({m.name: self.genomz_type(m.type, s.scope, m.pos) for m in s.members})
        self._types[id(s)] = result
        return result

    def initial(self, type_: Type, init: t.Init | None, scope: str) -> tuple[Any, str | None, bool]:
        """(default value, doc, has a value) of an initializer for a value of ``type_``;
        a value that does not fit is a syntax error, as genom3 has it."""
        if init is None:
            return None, None, False
        if init.value is None:
            return None, init.doc, False
        value = self._init_value(type_, init.value, scope, init.pos)
        try:
            return type_.validate(value), init.doc, True
        except ValidationError as e:
            raise t.GenError(init.pos, f"invalid initializer: {e}", 2) from None

    def _init_value(self, type_: Type, value: Any, scope: str, pos: t.Pos) -> Any:
        if isinstance(value, str):
            return value
        if isinstance(value, tuple) and value[0] not in ("member", "index"):
            return self.value(value, scope)
        items = value if isinstance(value, list) else [t.Init(value, None, pos)]
        if isinstance(type_, Struct):
            return self._init_struct(type_, items, scope, pos)
        if isinstance(type_, Array):
            return self._init_array(type_, items, scope, pos)
        if len(items) == 1 and items[0].value is not None:
            return self._init_value(type_, items[0].value, scope, pos)
        raise t.GenError(pos, "invalid initializer: too many values", 2)

    def _init_struct(self, type_: Struct, items: list[t.Init], scope: str, pos: t.Pos) -> dict:
        names = list(type_.fields)
        out = type_.default()
        index = 0
        for item in items:
            v = item.value
            if isinstance(v, tuple) and v[0] == "member":
                if v[1] not in type_.fields:
                    raise t.GenError(item.pos, f"unknown member {v[1]}", 2)
                index, v = names.index(v[1]), v[2]
            if index >= len(names):
                raise t.GenError(item.pos, "too many initializers", 2)
            if v is not None and not (isinstance(v, t.Init) and v.value is None):
                inner = v.value if isinstance(v, t.Init) else v
                if inner is not None:
                    out[names[index]] = self._init_value(type_.fields[names[index]].type, inner, scope, item.pos)
            index += 1
        return out

    def _init_array(self, type_: Array, items: list[t.Init], scope: str, pos: t.Pos) -> list:
        out = type_.default()
        index = 0
        for item in items:
            v = item.value
            if isinstance(v, tuple) and v[0] == "index":
                index = self.value(v[1], scope)
                v = v[2]
            if type_.size is not None and (not isinstance(index, int) or index >= type_.size):
                raise t.GenError(item.pos, "too many initializers", 2)
            while len(out) <= index:
                out.append(type_.item.default())
            inner = v.value if isinstance(v, t.Init) else v
            if inner is not None:
                out[index] = self._init_value(type_.item, inner, scope, item.pos)
            index += 1
        return out
