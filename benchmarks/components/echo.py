"""A component for benchmarks/transport.py: an Echo function and an Emit activity.

Emit stamps each sample with the system-wide monotonic clock (CLOCK_MONOTONIC), which is the
same in every process of a machine: that is what lets the reader measure one-way latency. Codels
otherwise read time from the runtime's clock only; this one measures the transport itself.
"""

import time

from genomz.model import Activity, Codel, Component, Field, Function, Port, Task
from genomz.types import Array, Float, Int, Struct

BLOB = Struct(t_ns=Int(), data=Array(Float(), size=20))
"""About 200 bytes of MessagePack: a stamp and twenty floats."""
PERIOD_S = 0.001


def echo(input, output) -> None:
    output.blob = input.blob


def emit_start(input, local) -> str:
    local.left = input.n
    return "emit"


def emit(port, local) -> str:
    port.Data.write({"t_ns": time.monotonic_ns(), "data": [0.123456789] * 20})
    local.left = local.left - 1
    return "ether" if local.left <= 0 else "pause::emit"


component = Component(
    name="echo",
    ports=[Port.out("Data", BLOB)],
    tasks=[Task("emitter", period_s=PERIOD_S)],
    services=[
        Function("Echo", inputs={"blob": BLOB}, outputs={"blob": BLOB},
                 codel=Codel(echo, reads=["input.blob"], writes=["output.blob"])),
        Activity("Emit", task="emitter", inputs={"n": Field(Int(minimum=1))}, locals={"left": Int()},
                 codels=[Codel(emit_start, yields=["emit"], reads=["input.n"], writes=["local.left"]),
                         Codel(emit, states=["emit"], yields=["pause::emit", "ether"],
                               writes=["port.Data", "local.left"])]),
    ],
)
