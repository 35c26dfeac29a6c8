"""The force sensor driver interface: the raw 6-axis wrench of the wrist F/T sensor.

"Raw" means exactly what the sensor gives: in the sensor's own frame, with its bias and noise,
and including the weight of everything mounted past it (the pen holder and pen). Unbiasing,
gravity compensation and filtering belong to the force component, not to the driver.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class WrenchSample:
    """One F/T sample in the sensor frame: force N, torque N·m, and its time stamp, s.

    ``stamp_s`` is when the sensor took the sample; two reads that return the same stamp return
    the same sample (the sensor runs at its own rate, 100 Hz for H2bis).
    """

    force_n: tuple[float, float, float]
    torque_nm: tuple[float, float, float]
    stamp_s: float


@runtime_checkable
class ForceSensorDriver(Protocol):
    """The wrist force/torque sensor."""

    def read_wrench(self) -> WrenchSample:
        """The latest sample taken by the sensor."""
        ...
