"""Parsing preprocessed GenoM3 text into :mod:`genomz.gen.tree`, with lark (LALR).

Syntax errors become :class:`GenError` with status 2 at the file, line and column the
offending token comes from (through the preprocessor's line origins).
"""

from __future__ import annotations

import ast as python_ast
import math
from functools import cache
from pathlib import Path

from lark import Lark, Token, Transformer, Tree, v_args
from lark.tree import Meta
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from genomz.excerpt import excerpt
from genomz.gen import tree as t
from genomz.gen.constants import INT_MAX
from genomz.gen.limits import GENOM_SUFFIXES, Deadline, genom_named
from genomz.gen.preprocess import Preprocessed

__all__ = ["parse"]


@cache
def _parser() -> Lark:
    grammar = (Path(__file__).parent / "grammar.lark").read_text()
    return Lark(grammar, parser="lalr", lexer="contextual", propagate_positions=True, maybe_placeholders=False)


def parse(pre: Preprocessed, deadline: Deadline) -> t.Specification:
    """The specification in ``pre``; :class:`GenError` (status 2) on a syntax error, or when
    ``deadline`` passes."""
    try:
        tree = _parse_tree(pre, deadline)
        statements = _Build(pre).transform(tree)
    except UnexpectedInput as e:
        raise _syntax_error(pre, e) from None
    except VisitError as e:
        if isinstance(e.orig_exc, t.GenError):
            raise e.orig_exc from None
        raise
    return t.Specification(statements)


def _parse_tree(pre: Preprocessed, deadline: Deadline) -> Tree:
    """lark's LALR parse, token by token, so that the deadline is checked along."""
    parser = _parser().parse_interactive(pre.text)
    token = None
    for count, token in enumerate(parser.iter_parse(), 1):
        if count % 1024 == 0:
            deadline.check(*pre.origin(token.line or 0))
    return parser.feed_eof(token)


def _syntax_error(pre: Preprocessed, e: UnexpectedInput) -> t.GenError:
    line, col = getattr(e, "line", 0) or 0, getattr(e, "column", 0) or 0
    file, src_line = pre.origin(line)
    pos = t.Pos(file, src_line, col)
    if not genom_named(file):
        return t.GenError(pos, f"syntax error (not quoted: the file is not a {', '.join(GENOM_SUFFIXES)} file)", 2)
    if isinstance(e, UnexpectedToken):
        if e.token.type == "$END":
            return t.GenError(pos, "syntax error, unexpected end of file", 2)
        return t.GenError(pos, f"syntax error, unexpected {excerpt(str(e.token))}", 2)
    if isinstance(e, UnexpectedCharacters):
        return t.GenError(pos, f"syntax error, unexpected character {excerpt(e.char)}", 2)
    if isinstance(e, UnexpectedEOF):
        return t.GenError(pos, "syntax error, unexpected end of file", 2)
    return t.GenError(pos, "syntax error", 2)


def _string(tok: Token) -> str:
    """A C string literal's value."""
    try:
        return python_ast.literal_eval(str(tok))
    except (ValueError, SyntaxError):
        return str(tok)[1:-1]


def _int(text: str) -> int:
    text = text.rstrip("uUlL")
    if text.lower().startswith("0x"):
        return int(text, 16)
    if len(text) > 1 and text.startswith("0"):
        return int(text, 8)
    return int(text)


class _Params:
    """A service's parameter list, told apart from its property block."""

    def __init__(self, params: list[t.Param]):
        self.params = params


class _Build(Transformer):
    """Lark tree to :mod:`genomz.gen.tree` (each method named after its grammar rule)."""

    def __init__(self, pre: Preprocessed):
        super().__init__()
        self.pre = pre

    def pos(self, item: Token | Meta) -> t.Pos:
        """Where a token or a rule's first token comes from."""
        file, src_line = self.pre.origin(getattr(item, "line", 0) or 0)
        return t.Pos(file, src_line, getattr(item, "column", 0) or 0)

    # -- top level --
    def start(self, items):
        return list(items)

    def _component(self, kind, items):
        name, *rest = items
        return t.ComponentD(str(name), kind, self.pos(name), rest[0] if rest else [])

    def component(self, items):
        return self._component("component", items)

    def interface(self, items):
        return self._component("interface", items)

    def body(self, items):
        return list(items)

    def block(self, items):
        return list(items)

    # -- properties --
    def _prop(name):  # noqa: N805 - a factory of transformer methods
        @v_args(meta=True)
        def build(self, meta, items):
            values = [i for i in items if not (isinstance(i, Token) and i.type in _KEYWORD_TERMINALS)]
            return t.Prop(name, values, self.pos(meta))
        return build

    prop_doc = _prop("doc")
    prop_version = _prop("version")
    prop_lang = _prop("lang")
    prop_email = _prop("email")
    prop_require = _prop("require")
    prop_codels_require = _prop("codels-require")
    prop_clock_rate = _prop("clock-rate")
    prop_provides = _prop("provides")
    prop_uses = _prop("uses")
    prop_extends = _prop("extends")
    prop_period = _prop("period")
    prop_delay = _prop("delay")
    prop_priority = _prop("priority")
    prop_scheduling = _prop("scheduling")
    prop_stack = _prop("stack")
    prop_interrupts = _prop("interrupts")
    prop_before = _prop("before")
    prop_after = _prop("after")
    prop_validate = _prop("validate")
    prop_local = _prop("local")
    prop_throws = _prop("throws")
    del _prop

    def property_stmt(self, items):
        return items[0]

    @v_args(meta=True)
    def task_ref(self, meta, items):
        return t.Prop("task", [str(items[0])], self.pos(meta))

    @v_args(meta=True)
    def codel_property(self, meta, items):
        codel = items[-1]
        codel.is_async = len(items) > 1
        return t.Prop("codel", [codel], self.pos(meta))

    def codel(self, items):
        name, *params = items
        return t.Codel(str(name), params[0] if params else [], self.pos(name))

    def fsm_codel(self, items):
        states, name, *rest = items
        yields = rest[-1]
        params = rest[0] if len(rest) == 2 else []
        return t.Codel(str(name), params, self.pos(name), states, yields)

    def event_list(self, items):
        return list(items)

    def event(self, items):
        return t.Event(str(items[-1]), len(items) == 2, self.pos(items[-1]))

    def codel_params(self, items):
        return list(items)

    def param_src(self, items):
        return str(items[0])

    def param_dir(self, items):
        return items[0]

    def port_dir(self, items):
        return str(items[0])

    def service_kind(self, items):
        return str(items[0])

    def codel_param(self, items):
        src = items[0] if len(items) == 3 else None
        direction, (path, rename) = items[-2], items[-1]
        return t.CodelParam(src, str(direction), path, rename, self.pos(direction))

    def param_plain(self, items):
        return items[0], None

    def param_renamed(self, items):
        return items[0], str(items[-1])

    def param_whole(self, items):
        return [], str(items[-1])

    def param_path(self, items):
        return [str(items[0])] + items[1:]

    def param_member(self, items):
        return str(items[0])

    def param_index(self, items):
        return ("index", items[0])

    # -- component constructs --
    @v_args(meta=True)
    def ids(self, meta, items):
        return t.Ids([m for group in items for m in group], self.pos(meta))

    def task(self, items):
        name, *rest = items
        return t.Task(str(name), self.pos(name), rest[0] if rest else [])

    def port(self, items):
        multiple = any(isinstance(i, Token) and i.type == "MULTIPLE" for i in items)
        items = [i for i in items if not (isinstance(i, Token) and i.type == "MULTIPLE")]
        direction, type_, name, *rest = items
        return t.Port(str(name), direction, multiple, type_, self.pos(name), rest[0] if rest else [])

    def attribute(self, items):
        return self._service("attribute", items)

    def service(self, items):
        return self._service(str(items[0]), items[1:])

    def _service(self, kind: str, items: list):
        name, *rest = items
        params = rest.pop(0).params if rest and isinstance(rest[0], _Params) else []
        return t.Service(str(name), kind, self.pos(name), params, rest[0] if rest else [])

    def attr_params(self, items):
        return _Params(list(items))

    service_params = attr_params

    def attr_param(self, items):
        direction, (path, rename), *init = items
        name = rename or next((p for p in reversed(path) if isinstance(p, str)), "")
        return t.Param(str(direction), name, self.pos(direction), None, path, init[0] if init else None)

    def service_param(self, items):
        direction, type_, (name, dims), *init = items
        type_ = t.ArrayT(type_, dims) if dims else type_
        return t.Param(str(direction), str(name), self.pos(name), type_, [str(name)], init[0] if init else None)

    def initializer_opt(self, items):
        return items[0]

    # -- initializers --
    @v_args(meta=True)
    def init_plain(self, meta, items):
        return t.Init(items[0], None, self.pos(meta))

    @v_args(meta=True)
    def init_doc_only(self, meta, items):
        return t.Init(None, items[0], self.pos(meta))

    @v_args(meta=True)
    def init_doc(self, meta, items):
        return t.Init(items[0], items[1], self.pos(meta))

    def init_expr(self, items):
        return items[0]

    def init_compound(self, items):
        return items[0] if items else []

    def initializers(self, items):
        return list(items)

    def init_indexed(self, items):
        return ("index", items[0], items[1] if len(items) > 1 else None)

    def init_member(self, items):
        return ("member", str(items[0]), items[1] if len(items) > 1 else None)

    # -- IDL --
    def module(self, items):
        name, *body = items
        return t.Module(str(name), body, self.pos(name))

    def const_dcl(self, items):
        type_, name, value = items
        return t.Const(str(name), type_, value, self.pos(name))

    def typedef(self, items):
        type_, declarators = items
        return [t.Typedef(str(n), t.ArrayT(type_, dims) if dims else type_, self.pos(n)) for n, dims in declarators]

    def native(self, items):
        return t.Native(str(items[0]), self.pos(items[0]))

    def exceptions(self, items):
        return list(items)

    def exception_dcl(self, items):
        name, *members = items
        return t.ExceptionD(str(name), [m for group in members for m in group], self.pos(name))

    def type_statement(self, items):
        return t.TypeStatement(items[0])

    def forward_dcl(self, items):
        return t.ForwardT(str(items[1]), self.pos(items[1]))

    def member(self, items):
        type_, declarators = items
        return [t.Member(str(n), t.ArrayT(type_, dims) if dims else type_, self.pos(n)) for n, dims in declarators]

    def declarators(self, items):
        return list(items)

    def declarator(self, items):
        return items[0], list(items[1:])

    def array_size(self, items):
        return items[0]

    def named_type(self, items):
        name, pos = items[0]
        return t.Named(name, pos)

    def base_type(self, items):
        kind = " ".join(str(items[0]).split())
        return t.Base("char" if kind == "wchar" else kind)

    def t_sequence(self, items):
        return t.SequenceT(items[0], items[1] if len(items) > 1 else None)

    def t_optional(self, items):
        return t.OptionalT(items[0])

    def t_string(self, items):
        return t.StringT(items[0] if items else None)

    def t_fixed(self, _):
        return t.FixedT()

    def struct_type(self, items):
        name, *members = items
        return t.StructT(str(name), [m for group in members for m in group], self.pos(name))

    def union_type(self, items):
        name, switch, *cases = items
        return t.UnionT(str(name), switch, list(cases), self.pos(name))

    def case(self, items):
        type_, (name, dims) = items[-2], items[-1]
        return t.Member(str(name), t.ArrayT(type_, dims) if dims else type_, self.pos(name))

    def case_label(self, items):
        return None

    def enum_type(self, items):
        name, *values = items
        return t.EnumT(str(name), [str(v) for v in values], self.pos(name))

    def scoped_name(self, items):
        root = isinstance(items[0], Token) and items[0].type == "ROOT"
        names = [str(i) for i in items if not (isinstance(i, Token) and i.type == "ROOT")]
        first = items[1] if root else items[0]
        return ("::" if root else "") + "::".join(names), self.pos(first)

    def ident(self, items):
        return items[0]

    # -- expressions --
    def e_int(self, items):
        text = str(items[0])
        try:
            value = _int(text)
        except ValueError:
            raise t.GenError(self.pos(items[0]), f"invalid integer constant {text}", 2) from None
        if value > INT_MAX:
            raise t.GenError(self.pos(items[0]), f"integer constant {text} out of range (at most 2^64-1)", 2)
        return ("int", value)

    def e_float(self, items):
        value = float(str(items[0]).rstrip("fFdD"))
        if not math.isfinite(value):
            raise t.GenError(self.pos(items[0]), f"floating constant {items[0]} out of the range of a double", 2)
        return ("float", value)

    def e_char(self, items):
        return ("char", _string(items[0]))

    def string_literals(self, items):
        return "".join(_string(i) for i in items)

    def e_true(self, _):
        return ("bool", True)

    def e_false(self, _):
        return ("bool", False)

    def e_name(self, items):
        name, pos = items[0]
        return ("name", name, pos)

    def _binary(op):  # noqa: N805
        return lambda self, items: (op, items[0], items[-1])

    e_or, e_xor, e_and = _binary("|"), _binary("^"), _binary("&")
    e_shr, e_shl = _binary(">>"), _binary("<<")
    e_add, e_sub, e_mul, e_div, e_mod = _binary("+"), _binary("-"), _binary("*"), _binary("/"), _binary("%")
    del _binary

    def e_neg(self, items):
        return ("neg", items[0])

    def e_inv(self, items):
        return ("~", items[-1])

    def string_list(self, items):
        return list(items)

    def ident_list(self, items):
        return [str(i) for i in items]

    def time_unit(self, items):
        return ("unit", str(items[0]))

    size_unit = time_unit


_KEYWORD_TERMINALS = frozenset({"CODELS_REQUIRE", "CLOCK_RATE", "REAL_TIME"})
"""The keywords a property keeps among its children (the named, hyphenated ones): not values."""
