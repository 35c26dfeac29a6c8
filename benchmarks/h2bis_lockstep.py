"""Lockstep speed of the H2bis actuator level: the twin, locomotion, arm and force components.

    .venv/bin/python benchmarks/h2bis_lockstep.py [--seconds 4]

A clock master ticks at 200 Hz (one tick = one 5 ms twin tick) as fast as the components allow,
while locomotion drives an arc and the arm moves to the writing pose (so that every loop works).
Rows: one process per component (as a deployment runs them), all four in one process, and four
idle components, one process each, whose 5 ms task runs an empty codel: the lockstep's own cost,
which the last column sets against the first row's tick. The rows of one process per component
come twice: ticks, reports and the port samples that travel with them over the clock link (Unix
datagrams, as the launcher sets it up on one machine), and all of it over Zenoh (as for
processes on other machines). Real-time factor = simulated time / wall time. Prints one table,
then one JSON object.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import genomz  # noqa: E402
from codels.control.model import NOMINAL_WRITING_Q_ARM  # noqa: E402
from genomz.deploy.wiring import file_wiring  # noqa: E402
from genomz.runtime.lockstep.link import new_link_address  # noqa: E402
from genomz.runtime.lockstep import ClockMaster  # noqa: E402
from genomz.process import ComponentPlan, ProcessPlan  # noqa: E402
from genomz.procs import stop_processes  # noqa: E402

TICK_HZ = 200.0
COMPONENTS = {"twin": "components/twin.py", "locomotion": "components/locomotion.py",
              "arm": "components/arm.py", "force": "components/force.py"}
ROBOT_WIRING = file_wiring(ROOT / "deploy" / "components.toml")
"""Who reads whom, as the robot's deployments wire it."""


IDLE_SPEC = """\
from genomz.model import Codel, Component, Task


def nothing() -> None:
    pass


component = Component(name={name!r}, doc="an idle lockstep participant (benchmarks/h2bis_lockstep.py)",
                      tasks=[Task("tick", period_s={period_s!r}, cycle=Codel(nothing))])
"""


def start(folder: Path, ns: str, groups: dict[str, list[str]],
          specs: dict[str, str], link: str | None) -> list[subprocess.Popen]:
    procs = []
    for name, members in groups.items():
        plan = ProcessPlan(name=name, ns=ns, clock="lockstep", clock_link=link,
                           components=[ComponentPlan(specs[m], base=str(ROOT), connections=ROBOT_WIRING.get(m, {}))
                                       for m in members])
        path = folder / f"{name}.json"
        path.write_text(plan.to_json())
        procs.append(subprocess.Popen([sys.executable, "-m", "genomz.process", str(path)],
                                      cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    return procs


def measure(groups: dict[str, list[str]], specs: dict[str, str], seconds: float,
            set_in_motion: Callable[[dict[str, genomz.ComponentProxy]], None] = lambda proxies: None,
            link: bool = True) -> dict:
    """Host ``groups`` (process -> components, found in ``specs``), tick them 20 times, call
    ``set_in_motion`` with their proxies, then time ``seconds`` of simulated time; the ticks
    over the clock link, or over Zenoh."""
    ns = f"bench_h2bis_{len(groups)}_{int(time.time() * 1e3) % 100000}"
    names = [n for members in groups.values() for n in members]
    address = new_link_address() if link else None
    with tempfile.TemporaryDirectory() as folder, genomz.connect(ns=ns) as g:
        procs = start(Path(folder), ns, groups, specs, address)
        try:
            proxies = {n: g.component(n, timeout=30) for n in names}
            master = ClockMaster(g.session, ns, names, rate_hz=TICK_HZ, link=address).start(ticks=20)
            master.wait_tick(19, 30)
            set_in_motion(proxies)
            ticks = int(seconds * TICK_HZ)
            t0 = time.perf_counter()
            master.resume(ticks)
            master.wait_tick(20 + ticks - 1, 600)
            wall = time.perf_counter() - t0
            master.stop()
            for p in proxies.values():
                p.kill()
        finally:
            stop_processes(procs, [(None, 10.0), (signal.SIGKILL, 5.0)])
    return {"processes": len(groups), "ticks": ticks, "wall_s": wall, "ticks_per_s": ticks / wall,
            "rtf": seconds / wall}


def drive_and_move(seconds: float) -> Callable[[dict[str, genomz.ComponentProxy]], None]:
    """Locomotion drives an arc for ``seconds``, the arm moves to the writing pose."""
    def set_in_motion(proxies: dict[str, genomz.ComponentProxy]) -> None:
        proxies["locomotion"].Drive(v_mps=0.3, omega_radps=0.2, duration_s=seconds, wait=False)
        proxies["arm"].MoveJoints(q_rad=NOMINAL_WRITING_Q_ARM.tolist(), wait=False)
    return set_in_motion


def measure_idle(count: int, seconds: float, link: bool = True) -> dict:
    """``count`` idle components, one process each, ticked for ``seconds`` of simulated time."""
    with tempfile.TemporaryDirectory() as folder:
        specs = {}
        for i in range(count):
            name = f"idle{i}"
            specs[name] = str(Path(folder) / f"{name}.py")
            Path(specs[name]).write_text(IDLE_SPEC.format(name=name, period_s=1.0 / TICK_HZ))
        return measure({n: [n] for n in specs}, specs, seconds, link=link)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per row")
    args = parser.parse_args()
    moving = drive_and_move(args.seconds)
    each = {n: [n] for n in COMPONENTS}
    rows = [("one process each", measure(each, COMPONENTS, args.seconds, moving)),
            ("one process each, ticks over Zenoh", measure(each, COMPONENTS, args.seconds, moving, link=False)),
            ("all in one process", measure({"all": list(COMPONENTS)}, COMPONENTS, args.seconds, moving)),
            (f"{len(COMPONENTS)} idle components", measure_idle(len(COMPONENTS), args.seconds)),
            (f"{len(COMPONENTS)} idle components, ticks over Zenoh", measure_idle(len(COMPONENTS), args.seconds, link=False))]
    first_ms = 1e3 / rows[0][1]["ticks_per_s"]
    width = max(len(label) for label, _ in rows)
    print(f"{'layout':<{width}} {'ticks/s':>8} {'RTF':>6} {'ms/tick':>8} {'/ first row':>12}")
    for label, r in rows:
        ms = 1e3 / r["ticks_per_s"]
        print(f"{label:<{width}} {r['ticks_per_s']:8.0f} {r['rtf']:6.2f} {ms:8.2f} {ms / first_ms:12.2f}")
    print(json.dumps({label: {k: round(v, 3) for k, v in r.items()} for label, r in rows}))


if __name__ == "__main__":
    main()
