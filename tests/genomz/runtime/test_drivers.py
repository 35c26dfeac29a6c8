"""Driver slots: the deployment's choice checked against the declaration, drivers built and closed."""

from __future__ import annotations

import pytest

from genomz.model import Component, DeclarationError, Driver
from genomz.runtime.drivers import DriverContext, build_drivers, close_drivers, driver_choices


class FakeDriver:
    def __init__(self, ctx: DriverContext):
        self.ctx = ctx
        self.closed = False

    def close(self) -> None:
        self.closed = True


def component(default: str | None = "sim") -> Component:
    return Component(name="c", drivers={"platform": Driver(FakeDriver, {"sim": FakeDriver, "bridge": FakeDriver},
                                                           default=default)})


def test_an_unset_slot_takes_its_default_kind():
    assert driver_choices(component(), {}) == {"platform": ("sim", {})}


def test_a_kind_with_settings_splits_the_kind_from_its_settings():
    chosen = driver_choices(component(), {"platform": {"kind": "bridge", "host": "10.0.0.2", "port": 5000}})
    assert chosen == {"platform": ("bridge", {"host": "10.0.0.2", "port": 5000})}


def test_settings_without_a_kind_keep_the_default_kind():
    assert driver_choices(component(), {"platform": {"host": "h"}}) == {"platform": ("sim", {"host": "h"})}


@pytest.mark.parametrize("config,default,message", [
    ({"wheels": "sim"}, "sim", "c: unknown driver slot 'wheels' (declared: platform)"),
    ({"platform": "vxworks"}, "sim", "c: unknown driver 'vxworks' for platform (one of bridge, sim)"),
    ({}, None, "c: driver platform needs a kind (one of bridge, sim)"),
])
def test_a_bad_choice_is_refused_naming_the_component_and_the_choices(config, default, message):
    with pytest.raises(DeclarationError) as e:
        driver_choices(component(default), config)
    assert str(e.value) == message


def test_drivers_are_built_with_their_context_and_closed():
    log: list[str] = []
    ports, clock = {"state": object()}, object()
    drivers = build_drivers(component(), {"platform": {"kind": "bridge", "host": "h"}}, ports, clock, log.append)
    ctx = drivers["platform"].ctx
    assert (ctx.component, ctx.slot, ctx.settings, ctx.ports, ctx.clock) == ("c", "platform", {"host": "h"}, ports, clock)
    ctx.log("hello")
    assert log == ["hello"]
    close_drivers({**drivers, "plain": object()})  # a driver without close() is left alone
    assert drivers["platform"].closed
