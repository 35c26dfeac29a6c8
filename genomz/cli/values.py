"""Values typed on the command line: call inputs (``name=value``, positional, ``--input`` JSON),
targets (``demo.SetSpeed``, ``demo/Mobile``), fields of a value (``pose.x``), and the types of
numeric options."""

from __future__ import annotations

import argparse
import json
import re
from typing import Any, Sequence

from genomz.cli.console import UsageError
from genomz.cli.render import describe_schema
from genomz.excerpt import excerpt
from genomz.interface import Interface, PortInfo, ServiceInfo
from genomz.suggest import closest
from genomz.types import (
    REQUIRED, Array, Bool, Enum, Field, Float, Int, Optional, Str, Struct, Type, ValidationError,
)

__all__ = ["parse_value", "inputs_from_args", "extract_field", "split_target", "find_service", "find_port",
           "did_you_mean", "component_name", "positive_int", "positive_s", "positive_hz", "add_timeout",
           "DEFAULT_TIMEOUT_S", "type_of_schema", "port_value"]

DEFAULT_TIMEOUT_S = 2.0
"""How long a verb waits for a component to show up before it says nothing answered."""
_NAME_VALUE = re.compile(r"^([A-Za-z_]\w*)=(.*)$", re.DOTALL)
_NOT_IN_NAMES = "*$?#/"
"""Characters no component name has: Zenoh's wildcards (``*``, ``**``, ``$*``), its reserved
characters (``?``, ``#``) and the key separator: a name is one chunk of a key, never a pattern."""


def did_you_mean(name: str, known: Sequence[str]) -> str:
    """``; did you mean GotoPosition?`` for the closest of ``known``, or nothing."""
    close = closest(name, known)
    return f"; did you mean {close}?" if close else ""


def split_target(target: str, separator: str, what: str) -> tuple[str, str]:
    """``demo.SetSpeed`` → (demo, SetSpeed); ``demo/Mobile`` with separator "/"."""
    comp, sep, name = target.partition(separator)
    if not (comp and sep and name):
        raise UsageError(f"expected COMPONENT{separator}{what}, got {target!r}")
    return component_name(comp), component_name(name, what.lower())


def component_name(text: str, what: str = "component") -> str:
    """``text`` as the name of one component (or of one of its ports or services), or
    :class:`UsageError`: a verb acts on one, so a wildcard (``*``, ``**``, ``$*``), ``?``,
    ``#``, a ``/`` (an empty chunk, a chunk more), a space or an empty name is refused."""
    bad = sorted({c for c in text if c in _NOT_IN_NAMES or c.isspace()})
    if not text or bad:
        why = "it is empty" if not text else f"it has {' '.join(repr(c) for c in bad)}"
        raise UsageError(f"{text!r} is not a {what} name: {why} (a name is one chunk of a key, never a "
                         f"pattern: * $ ? # / and spaces are refused)")
    return text


def parse_value(text: str, schema: dict | None = None) -> Any:
    """A command-line value: JSON when it parses (``0.5``, ``-2``, ``true``, ``{"x": 1}``),
    else the text itself. For a string input, the text is taken as it is unless quoted JSON."""
    try:
        value = json.loads(text)
    except ValueError:
        return text
    if schema is not None and schema.get("type") == "string" and not isinstance(value, str):
        return text
    return value


def inputs_from_args(service: ServiceInfo, tokens: Sequence[str], input_json: str | None = None) -> list[Any]:
    """The full input list of a call, in declaration order, defaults filled in, from
    ``name=value`` tokens, positional tokens (declaration order) and ``--input`` JSON.
    Raises :class:`UsageError` naming the argument at fault."""
    props: dict[str, dict] = service.inputs.get("properties", {})
    names = list(props)
    given: dict[str, Any] = _json_object(input_json) if input_json is not None else {}
    for name in given:
        _check_input_name(service, name)
    positional = 0
    for token in tokens:
        if token == "--":
            continue
        if token.startswith("--"):
            raise UsageError(f"unknown option {token}")
        named = _NAME_VALUE.match(token)
        if named:
            name, text = named.groups()
            _check_input_name(service, name)
        else:
            if positional >= len(names):
                raise UsageError(f"takes {len(names)} input{'s' * (len(names) != 1)}, got an extra argument {token!r}")
            name, text = names[positional], token
            positional += 1
        if name in given:
            raise UsageError(f"input {name!r} given twice")
        given[name] = parse_value(text, props[name])
    missing = [n for n in service.inputs.get("required", []) if n not in given]
    if missing:
        n = missing[0]
        raise UsageError(f"missing input {n!r} ({describe_schema(props[n])}"
                         f"{': ' + props[n]['description'] if props[n].get('description') else ''})")
    return [given[n] if n in given else props[n].get("default") for n in names]


def _check_input_name(service: ServiceInfo, name: str) -> None:
    names = service.input_names()
    if name not in names:
        raise UsageError(f"no input {name!r}{did_you_mean(name, names)} (inputs: {', '.join(names) or 'none'})")


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as e:
        raise UsageError(f"--input is not JSON: {e}") from None
    if not isinstance(value, dict):
        raise UsageError("--input must be a JSON object {\"name\": value, ...}")
    return value


def extract_field(value: Any, path: str | None) -> Any:
    """``value`` at a dotted path: ``pose.x``, ``tasks.0.name`` (or ``tasks[0].name``)."""
    if not path:
        return value
    here = value
    for part in path.replace("[", ".").replace("]", "").split("."):
        if isinstance(here, dict) and part in here:
            here = here[part]
        elif isinstance(here, list) and part.lstrip("-").isdigit() and -len(here) <= int(part) < len(here):
            here = here[int(part)]
        else:
            there = (f"fields {', '.join(here)}" if isinstance(here, dict) else
                     f"indexes 0..{len(here) - 1}" if isinstance(here, list) else "a value, no fields")
            raise UsageError(f"no field {part!r} in {path!r} (there: {there})")
    return here


def positive_int(text: str) -> int:
    """An option's positive integer (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _positive_float(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive {what}, got {text!r}")
    return value


def positive_s(text: str) -> float:
    """An option's positive, finite number of seconds (argparse type)."""
    return _positive_float(text, "number of seconds")


def positive_hz(text: str) -> float:
    """An option's positive, finite rate in Hz (argparse type)."""
    return _positive_float(text, "rate in Hz")


def add_timeout(p: argparse.ArgumentParser, default_s: float = DEFAULT_TIMEOUT_S) -> None:
    """A verb's ``--timeout S``: how long it waits for the component."""
    p.add_argument("--timeout", type=float, default=default_s, metavar="S",
                   help=f"seconds to wait for the component (default {default_s:g})")


def type_of_schema(schema: dict, path: str = "value") -> Type:
    """The interface type a port's JSON Schema describes (the inverse of ``Type.schema()``), to
    check a value exactly as the component will; :class:`UsageError` for a schema no value
    can be typed for (a runtime-only field)."""
    if "anyOf" in schema:
        others = [s for s in schema["anyOf"] if s.get("type") != "null"]
        if len(others) != 1:
            raise UsageError(f"{path}: a union type cannot be written from the command line")
        return Optional(type_of_schema(others[0], path))
    if "enum" in schema:
        return Enum(*map(str, schema["enum"]))
    kind = schema.get("type")
    if kind == "number":
        return Float(schema.get("minimum"), schema.get("maximum"))
    if kind == "integer":
        return Int(schema.get("minimum"), schema.get("maximum"))
    if kind == "boolean":
        return Bool()
    if kind == "string":
        return Str(schema.get("maxLength"))
    if kind == "array":
        fixed = schema.get("minItems") is not None and schema.get("minItems") == schema.get("maxItems")
        return Array(type_of_schema(schema.get("items", {}), f"{path}[]"), size=schema["minItems"] if fixed else None,
                     max_size=None if fixed else schema.get("maxItems"))
    if kind == "object":
        return Struct({name: Field(type_of_schema(p, f"{path}.{name}"), p.get("default", REQUIRED))
                       for name, p in schema.get("properties", {}).items()})
    raise UsageError(f"{path}: {schema.get('description') or 'a type'} cannot be written from the command line")


def port_value(tokens: Sequence[str], schema: dict) -> Any:
    """A port value from the command line, checked against the port's ``schema``: one JSON
    value (``'{"v_mps": 0.2}'``, ``0.5``), or ``name=value`` pairs for a struct's fields (each
    value JSON when it parses, else a string; missing fields take their defaults). Raises
    :class:`UsageError` naming the field at fault."""
    value_type = type_of_schema(schema)
    if all(_NAME_VALUE.match(t) for t in tokens) and schema.get("type") == "object":
        props = schema.get("properties", {})
        value: Any = {}
        for token in tokens:
            name, text = _NAME_VALUE.match(token).groups()  # type: ignore[union-attr]
            if name in value:
                raise UsageError(f"field {name!r} given twice")
            value[name] = parse_value(text, props.get(name))
    elif len(tokens) == 1:
        value = parse_value(tokens[0], schema)
    else:
        raise UsageError(f"expected one JSON value or name=value pairs, got {excerpt(' '.join(tokens))}")
    try:
        return value_type.validate(value)
    except ValidationError as e:
        raise UsageError(f"field {e.path!r}: {e.reason}" if e.path else f"value: {e.reason}") from None


def find_service(interface: Interface, service: str) -> ServiceInfo:
    """The declaration of ``service``, or a :class:`UsageError` that lists the known ones."""
    found = interface.service(service)
    if found is None:
        raise _not_declared(interface, "service", service, [s.name for s in interface.services])
    return found


def find_port(interface: Interface, port: str) -> PortInfo:
    """The declaration of ``port``, or a :class:`UsageError` that lists the known ones."""
    found = interface.port(port)
    if found is None:
        raise _not_declared(interface, "port", port, [p.name for p in interface.ports])
    return found


def _not_declared(interface: Interface, what: str, name: str, known: list[str]) -> UsageError:
    return UsageError(f"{interface.name} has no {what} {name!r}{did_you_mean(name, known)}"
                      f" ({what}s: {', '.join(known)})")
