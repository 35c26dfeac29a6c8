"""The one exception every driver raises when it cannot do what it was asked.

Codels catch :class:`DriverFault` whatever the driver kind (twin link, bridge): a component
does not need to know which hardware it runs on to react to its failures.
"""


class DriverFault(Exception):
    """A driver could not command or measure; it has made the hardware safe if it could."""


class NoMeasurement(DriverFault):
    """Nothing was measured yet (the sensor's port was never written)."""


def call_or_count(ids, call, *args):
    """``call(*args)``; on a :class:`DriverFault`, None, counted in ``ids.driver_faults``."""
    try:
        return call(*args)
    except DriverFault:
        ids.driver_faults = ids.driver_faults + 1
        return None
