"""What differs between realtime and lockstep execution is the clock's to say: a host runs on any
clock that implements the protocol, and asks it, never its class, how ports and tasks behave."""

from genomz.model import Codel, Component, Port, Task
from genomz.runtime.clock import RealtimeClock
from genomz.runtime.host import ComponentHost
from genomz.transport import LOSSY, RELIABLE
from tests.support import unique_ns, wait_for


def nothing() -> None:
    pass


COMPONENT = Component(
    name="policy",
    ports=[Port.out("fast", float, lossy=True), Port.in_("feed", float)],
    tasks=[Task("loop", period_s=0.01, cycle=Codel(nothing)), Task("events")],
)


class KeepEverySampleClock(RealtimeClock):
    """A clock of a third kind: wall time, but no sample dropped, and it wants to know the ports."""

    may_drop_samples = False

    def __init__(self) -> None:
        super().__init__()
        self.attached: tuple[list[str], list[str]] | None = None
        self.port_changes = 0

    def attach(self, periodic_tasks, ports, out_samples) -> None:
        self.attached = (periodic_tasks, sorted(ports))
        self.out_samples = out_samples

    def port_listener(self):
        return self._count_change

    def _count_change(self) -> None:
        self.port_changes += 1


def test_a_host_asks_its_clock_whether_lossy_ports_may_drop_and_attaches_any_clock():
    clock = KeepEverySampleClock()
    host = ComponentHost(COMPONENT, ns=unique_ns("policy"), clock=clock).start()
    try:
        assert host.ports["fast"]._publisher.congestion_control == RELIABLE
        assert clock.attached == (["loop"], ["fast", "feed", "genom_state"])
        host.ports["fast"].write(1.5)
        assert clock.out_samples()["fast"][0] == 1
    finally:
        host.shutdown()


def test_the_realtime_clock_lets_lossy_ports_drop():
    host = ComponentHost(COMPONENT, ns=unique_ns("policy_rt")).start()
    try:
        assert host.ports["fast"]._publisher.congestion_control == LOSSY
    finally:
        host.shutdown()


def test_an_in_port_tells_the_listener_its_clock_gives_when_its_writer_comes():
    ns = unique_ns("policy_in")
    clock = KeepEverySampleClock()
    reader = ComponentHost(COMPONENT, ns=ns, clock=clock,
                           connections={"feed": "writer/fast"}).start()
    writer_decl = Component(name="writer", ports=[Port.out("fast", float)])
    writer = ComponentHost(writer_decl, ns=ns).start()
    try:
        writer.ports["fast"].write(2.0)
        assert wait_for(lambda: clock.port_changes > 0, timeout_s=20)
    finally:
        writer.shutdown()
        reader.shutdown()
