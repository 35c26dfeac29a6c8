"""In ports against a writer in another process: its samples, and its death known at once."""

import os
import signal
import time

from genomz.model import Field, Port
from genomz.runtime.ports import InPort
from tests.support import DEMO, hosted, unique_ns, wait_for

MOBILE = Port.in_("Mobile", {"position": Field(float), "speed": Field(float)})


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
