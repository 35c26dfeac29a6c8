"""Text for people: an interface's types, usage and help (``list``, ``doc``), values
(``call``, ``echo``), and an activity's live line."""

from __future__ import annotations

import json
import math
from typing import Any

from genomz.cli.columns import schema_fields
from genomz.cli.console import Console
from genomz.interface import Interface, PortInfo, ServiceInfo
from genomz.table import table

__all__ = ["describe_schema", "input_signature", "service_usage", "wrap_type", "format_value", "is_inline",
           "print_value", "progress_text", "list_lines", "component_doc", "service_doc", "port_doc"]

TYPE_WIDTH = 60
"""Port types longer than this wrap (at a ``, ``) onto more lines of their column; never cut."""


# -- the interface as text ------------------------------------------------------------------

def describe_schema(schema: dict) -> str:
    """A JSON Schema of the interface as a short type name: ``float``, ``float[6]``,
    ``{x: float, y: float}``, ``enum{a|b}``, ``int?``."""
    if "anyOf" in schema:
        others = [s for s in schema["anyOf"] if s.get("type") != "null"]
        inner = " | ".join(describe_schema(s) for s in others)
        return f"{inner}?" if len(others) < len(schema["anyOf"]) else inner
    kind = schema.get("type")
    if "enum" in schema:
        return "enum{" + "|".join(map(str, schema["enum"])) + "}"
    if kind == "array":
        fixed = schema.get("minItems") is not None and schema.get("minItems") == schema.get("maxItems")
        return f"{describe_schema(schema.get('items', {}))}[{schema['minItems'] if fixed else ''}]"
    if kind == "object":
        props = schema.get("properties", {})
        return "{" + ", ".join(f"{n}: {describe_schema(p)}" for n, p in props.items()) + "}"
    return {"number": "float", "integer": "int", "boolean": "bool", "string": "str"}.get(kind, "any")


def input_signature(name: str, schema: dict) -> str:
    """``speed: float = 0.1`` or ``position: float``."""
    text = f"{name}: {describe_schema(schema)}"
    return f"{text} = {json.dumps(schema['default'])}" if "default" in schema else text


def service_usage(component: str, service: ServiceInfo) -> str:
    """How to call it: ``demo.GotoPosition position=<float>``, optional inputs in brackets."""
    parts = [f"{component}.{service.name}"]
    required = service.required()
    for name, schema in service.inputs.get("properties", {}).items():
        arg = f"{name}=<{describe_schema(schema)}>"
        parts.append(arg if name in required else f"[{arg}]")
    return " ".join(parts)


def wrap_type(text: str, width: int = TYPE_WIDTH) -> list[str]:
    """A type as lines of at most ``width`` characters where it can be broken (after ``, ``),
    continuation lines indented by one space: the whole type, never cut."""
    pieces = text.replace(", ", ",\0").split("\0")
    lines = [pieces[0]]
    for piece in pieces[1:]:
        if len(lines[-1]) + 1 + len(piece) <= width:
            lines[-1] += " " + piece
        else:
            lines.append(" " + piece)
    return lines


def _port_rows(ports: tuple[PortInfo, ...], with_doc: bool) -> list[list[str]]:
    """A table's rows for ``ports``: name, direction, the whole type wrapped over rows (and the doc)."""
    rows = []
    for p in ports:
        first, *more = wrap_type(p.type)
        rows.append([p.name, p.direction, first] + ([p.doc] if with_doc else []))
        rows += [["", "", line] for line in more]
    return rows


def list_lines(interface: Interface) -> list[str]:
    """One component for ``genomz list``: its services (kind, inputs) and ports."""
    services = [[s.name, s.kind, ", ".join(input_signature(n, p) for n, p in s.inputs.get("properties", {}).items())]
                for s in interface.services]
    return [f"{interface.name}  {interface.doc}".rstrip(),
            "  services:", *table(services, "    "), "  ports:", *table(_port_rows(interface.ports, False), "    ")]


def component_doc(iface: Interface) -> list[str]:
    lines = [f"{iface.name} {iface.version}  {iface.doc}".rstrip(), ""]
    if iface.tasks:
        lines += ["tasks:", *table([[t.name, _period(t.period_s), t.doc] for t in iface.tasks])]
    lines += ["services:", *table([[s.name, s.kind, s.doc] for s in iface.services])]
    lines += ["ports:", *table(_port_rows(iface.ports, True))]
    if iface.exceptions:
        lines += ["exceptions:", *table([[x.name + " " + describe_schema(x.detail), x.doc] for x in iface.exceptions])]
    return lines


def service_doc(iface: Interface, s: ServiceInfo) -> list[str]:
    """The help text of one service: usage, inputs, outputs, exceptions, interrupts, task."""
    where = f" in task {s.task} ({_period(s.period_s)})" if s.task else ""
    lines = [f"{iface.name}.{s.name}  {s.kind}{where}"]
    if s.doc:
        lines.append(f"  {s.doc}")
    lines += ["", f"usage: {service_usage(iface.name, s)}"]
    lines += _fields_doc("inputs", s.inputs, show_required=True)
    lines += _fields_doc("outputs", s.outputs, show_required=False)
    if s.throws:
        lines += ["throws:", *table([_thrown_row(iface, t) for t in s.throws])]
    if s.interrupts:
        lines.append(f"interrupts: {', '.join(s.interrupts)}")
    return lines


def _thrown_row(iface: Interface, name: str) -> list[str]:
    """An exception a service throws: its name and detail's type, and its doc."""
    declared = iface.exception(name)
    if declared is None:
        return [name, ""]
    return [f"{name} {describe_schema(declared.detail)}", declared.doc]


def port_doc(iface: Interface, p: PortInfo) -> list[str]:
    """The help text of one port: direction, doc, whole type, and its fields with their
    types and docs (units)."""
    lines = [f"{iface.name}/{p.name}  {p.direction} port{' (lossy)' if p.lossy else ''}"]
    if p.doc:
        lines.append(f"  {p.doc}")
    lines += ["", "type:", *("  " + line for line in wrap_type(p.type))]
    rows = [[path, describe_schema(schema), schema.get("description", "")]
            for path, schema in schema_fields(p.schema)]
    return lines + ["fields:", *table(rows)]


def _fields_doc(title: str, schema: dict, show_required: bool) -> list[str]:
    props = schema.get("properties", {})
    if not props:
        return [f"{title}: none"]
    required = set(schema.get("required", []))
    rows = [[input_signature(n, p) if show_required else f"{n}: {describe_schema(p)}",
             ("(required) " if show_required and n in required else "") + p.get("description", "")]
            for n, p in props.items()]
    return [f"{title}:", *table(rows)]


def _period(period_s: float | None) -> str:
    return "no period" if period_s is None else f"period {period_s:g} s"


# -- values as text -------------------------------------------------------------------------

def format_scalar(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return json.dumps(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        text = f"{value:.10g}"
        return text if any(c in text for c in ".e") else text + ".0"
    if isinstance(value, str):
        return value if value and value.strip() == value and "\n" not in value else json.dumps(value)
    return str(value)


def format_value(value: Any, indent: str = "") -> list[str]:
    """A value as readable lines: ``name: value``, nested structs indented, arrays of numbers
    inline, arrays of structs as ``- `` items."""
    if isinstance(value, dict):
        lines = []
        for k, v in value.items():
            if is_inline(v):
                lines.append(f"{indent}{k}: {_inline(v)}")
            else:
                lines.append(f"{indent}{k}:")
                lines += format_value(v, indent + "  ")
        return lines or [f"{indent}{{}}"]
    if isinstance(value, list) and not is_inline(value):
        lines = []
        for item in value:
            sub = format_value(item, indent + "  ")
            lines.append(f"{indent}- {sub[0].lstrip()}")
            lines += sub[1:]
        return lines
    return [f"{indent}{_inline(value)}"]


def is_inline(value: Any) -> bool:
    if isinstance(value, dict):
        return not value
    if isinstance(value, list):
        return all(not isinstance(v, (dict, list)) for v in value)
    return True


def _inline(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(format_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}"
    return format_scalar(value)


def print_value(console: Console, value: Any, as_json: bool) -> None:
    if as_json:
        console.print(json.dumps(value))
    else:
        console.print("\n".join(format_value(value)))


def progress_text(label: str, rq_id: int, status: dict) -> str:
    """The live line: ``demo.GotoPosition #3 running main 1.2 s``."""
    parts = [f"{label} #{rq_id}", str(status.get("status", ""))]
    if status.get("state"):
        parts.append(str(status["state"]))
    if status.get("elapsed_s") is not None:
        parts.append(f"{status['elapsed_s']:.1f} s")
    return " ".join(parts)
