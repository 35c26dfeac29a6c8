"""In ports against a writer in another process: its samples, and its death known at once."""

import contextlib
import os
import signal
import time

from genomz.model import Field, Port
from genomz.runtime.ports import InPort, OutPort
from genomz.transport import Sample
from genomz.transport import open_session, pack_sample
from tests.support import DEMO, hosted, unique_ns, wait_for

MOBILE_FIELDS = {"position": Field(float), "speed": Field(float)}
MOBILE = Port.in_("Mobile", MOBILE_FIELDS)


def latest_seq(port: InPort) -> int:
    """The seq of the latest sample the port received, whatever it is pinned to (0: none)."""
    return port.progress()[1]


def test_the_writer_s_death_is_known_from_its_liveliness_within_a_second():
    with hosted(DEMO, "demo", unique_ns("writer_alive")) as (client, demo, proc):
        port = InPort(MOBILE, client.session, client.ns)
        try:
            port.connect("demo")
            assert wait_for(lambda: port.read() is not None, 5.0)  # the initial position, by query
            assert port.writer_alive()
            os.kill(proc.pid, signal.SIGKILL)
            killed = time.monotonic()
            assert wait_for(lambda: not port.writer_alive(), 5.0)
            noticed_s = time.monotonic() - killed
            print(f"writer's death noticed after {noticed_s * 1e3:.0f} ms")
            assert noticed_s < 1.0  # a staleness timeout would only say so much later, if ever
            assert port.read() is not None  # what it wrote stays readable
        finally:
            port.close()


@contextlib.contextmanager
def writer_and_reader(name: str):
    """An out port ``w/Mobile`` and an in port reading it, each on a session of its own, once
    the writer's session knows of the subscriber (it learns of it asynchronously: on a busy
    machine samples sent before then would reach the reader in part, or not at all)."""
    writer_session, reader_session = open_session(), open_session()
    ns = unique_ns(name)
    out = OutPort(Port.out("Mobile", MOBILE_FIELDS), writer_session, ns, "w", time.monotonic)
    port = InPort(MOBILE, reader_session, ns)
    try:
        port.connect("w/Mobile")
        assert wait_for(out.has_subscribers, 5.0)
        yield out, port
    finally:
        port.close()
        out.close()
        writer_session.close()
        reader_session.close()


def test_a_reader_that_does_not_read_keeps_the_latest_samples_and_never_holds_up_the_writer():
    """Samples wait in the reader's ring channel until it reads: a burst of four times what it
    keeps neither blocks the writer nor hides the newest sample; the oldest are dropped."""
    with writer_and_reader("ring") as (out, port):
        burst = 4 * InPort.HISTORY
        started = time.monotonic()
        for i in range(burst):
            out.write({"position": float(i), "speed": 0.0})
        print(f"{burst} samples written in {(time.monotonic() - started) * 1e3:.0f} ms, none read")
        assert wait_for(lambda: latest_seq(port) == burst, 5.0)
        assert port.read().value["position"] == burst - 1
        port.pin(burst - InPort.HISTORY // 2)
        assert port.read().seq == burst - InPort.HISTORY // 2  # a pinned read finds what it kept
        port.pin(1)
        assert port.read() is None  # the first samples went when the ring was full


def test_a_relayed_sample_is_read_like_one_from_zenoh_and_ends_the_zenoh_subscription():
    """Once the lockstep brings the writer's samples with its ticks, zenoh's copies would be a
    second delivery of each: the port stops taking them."""
    with writer_and_reader("relayed") as (out, port):
        out.write({"position": 1.0, "speed": 0.0})
        assert wait_for(lambda: latest_seq(port) == 1, 5.0)  # through zenoh
        port.take_relayed("w/Mobile", out.last()[1])  # the same sample, relayed: already here
        port.pin(1)
        assert port.read().seq == 1
        port.pin(None)
        port.take_relayed("elsewhere/Mobile", pack_sample(2.0, 2, {"position": 9.0, "speed": 0.0}))
        assert latest_seq(port) == 1  # a sample of a port we no longer read: not taken
        port.take_relayed("w/Mobile", pack_sample(2.0, 2, {"position": 2.0, "speed": 0.5}))
        assert port.read() == Sample({"position": 2.0, "speed": 0.5}, 2.0, 2)
        assert wait_for(lambda: not out.has_subscribers(), 5.0)  # the subscription went
        out.write({"position": 3.0, "speed": 0.0})
        time.sleep(0.3)
        assert latest_seq(port) == 2  # zenoh's copy of sample 3 did not come
