"""A component for benchmarks/exec_jitter.py: a 5 ms task running a light codel forever."""

import math

from genomz.model import Activity, Codel, Component, Field, Task

PERIOD_S = 0.005


def work(ids) -> str:
    """A light codel: a few microseconds of arithmetic."""
    ids.acc = (ids.acc + sum(math.sin(i * 0.1) for i in range(20))) % 1000.0
    return "pause::main"


def spin_start() -> str:
    return "main"


def stop_spinning() -> str:
    return "ether"


component = Component(
    name="ticker",
    ids={"acc": Field(float, 0.0)},
    tasks=[Task("tick", period_s=PERIOD_S)],
    services=[Activity("Spin", task="tick",
                       codels=[Codel(spin_start, yields=["main"]),
                               Codel(work, states=["main"], yields=["pause::main", "stop"], writes=["ids.acc"]),
                               Codel(stop_spinning, states=["stop"], yields=["ether"])])],
)
