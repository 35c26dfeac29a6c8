"""The short demo: host the demo component in its own process and drive it from the client.

    python examples/demo.py

Prints each request and what came back; the component process is stopped at the end.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import genomz

NS = f"demo_{int(time.time())}"


def show(what: str, result: object) -> None:
    print(f"  {what:<44} -> {result}")


def drive(demo: genomz.ComponentProxy) -> None:
    show("SetSpeed(speed=0.5)", demo.SetSpeed(speed=0.5))
    show("GetSpeed()", demo.GetSpeed())
    try:
        demo.SetSpeed(speed=3.0)
    except genomz.RemoteError as e:
        show("SetSpeed(speed=3.0)", f"refused: {e}")
    rq = demo.GotoPosition(position=1.0, wait=False)
    show("GotoPosition(position=1.0, wait=False)", f"request {rq.id}, {rq.status}")
    time.sleep(0.5)
    show("  ...half a second later, port Mobile", demo.port("Mobile").read().value)
    interrupting = demo.MoveDistance(distance=-0.5, wait=False)
    try:
        rq.wait(timeout=5)
    except genomz.Interrupted as e:
        show(f"request {rq.id} ended", e)
    show(f"MoveDistance(distance=-0.5) (request {interrupting.id})", interrupting.wait(timeout=10))
    try:
        demo.GotoPosition(position=42.0)
    except genomz.RemoteError as e:
        show("GotoPosition(position=42.0)", f"refused: {e}")
    state = demo.port("genom_state").read().value["tasks"][0]
    show("genom_state, task motion", f"{state['cycles']} cycles, {state['overruns']} overruns, "
                                     f"mean codel time {state['mean_s'] * 1e6:.0f} µs")


def main() -> int:
    root = Path(__file__).resolve().parent.parent
    print(f"hosting components/demo.py in its own process (namespace {NS})")
    proc = subprocess.Popen([sys.executable, "-m", "genomz.cli", "run", "components/demo.py", "--ns", NS],
                            cwd=root)
    try:
        with genomz.connect(ns=NS) as g:
            demo = g.component("demo", timeout=15)
            print(f"live components: {g.components()}")
            drive(demo)
            demo.kill()
        return proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(5)


if __name__ == "__main__":
    sys.exit(main())
