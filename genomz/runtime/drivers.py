"""Drivers: the hardware a component's codels reach through its declared driver slots.

The deployment chooses, per slot, one of the kinds the declaration offers, with its settings:
``drivers = { platform = "twin" }`` or ``{ platform = { kind = "bridge", host = "10.0.0.2" } }``.
The host builds each driver at start with a :class:`DriverContext` and closes it at exit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from genomz.model import Component, DeclarationError

__all__ = ["DriverContext", "driver_choices", "build_drivers", "close_drivers"]


@dataclass
class DriverContext:
    """What a driver factory gets: its settings, and the component's ports and clock (a
    simulated driver talks to the simulator through the component's declared ports, so that
    lockstep pins its readings like any other port)."""

    component: str
    slot: str
    settings: dict[str, Any]
    ports: Mapping[str, Any]
    clock: Any
    log: Callable[[str], None]
    extra: dict[str, Any] = field(default_factory=dict)


def driver_choices(comp: Component, config: Mapping[str, Any]) -> dict[str, tuple[str, dict]]:
    """Resolve ``{slot: kind or {kind, settings...}}`` against the declaration: ``{slot: (kind,
    settings)}``; refuses unknown slots, unknown kinds and slots left without a kind."""
    unknown = sorted(set(config) - set(comp.drivers))
    if unknown:
        raise DeclarationError(f"{comp.name}: unknown driver slot {unknown[0]!r} "
                               f"(declared: {', '.join(sorted(comp.drivers)) or 'none'})")
    out = {}
    for slot, decl in comp.drivers.items():
        chosen = config.get(slot, decl.default)
        settings: dict[str, Any] = {}
        if isinstance(chosen, Mapping):
            settings = {k: v for k, v in chosen.items() if k != "kind"}
            chosen = chosen.get("kind", decl.default)
        if chosen is None:
            raise DeclarationError(f"{comp.name}: driver {slot} needs a kind "
                                   f"(one of {', '.join(sorted(decl.kinds))})")
        if chosen not in decl.kinds:
            raise DeclarationError(f"{comp.name}: unknown driver {chosen!r} for {slot} "
                                   f"(one of {', '.join(sorted(decl.kinds))})")
        out[slot] = (chosen, settings)
    return out


def build_drivers(comp: Component, config: Mapping[str, Any], ports: Mapping[str, Any], clock: Any,
                  log: Callable[[str], None]) -> dict[str, Any]:
    drivers = {}
    for slot, (kind, settings) in driver_choices(comp, config).items():
        drivers[slot] = comp.drivers[slot].kinds[kind](
            DriverContext(comp.name, slot, settings, ports, clock, log))
    return drivers


def close_drivers(drivers: Mapping[str, Any]) -> None:
    for d in drivers.values():
        close = getattr(d, "close", None)
        if callable(close):
            close()
