"""benchmarks/deployed_profile.py's reading of py-spy's raw samples: each sample counted for the
layer of the innermost frame of the project's own code, library frames below it going to it."""

from __future__ import annotations

from benchmarks.deployed_profile import NATIVE, OTHER, ROOT, read_raw

BOOT = "Thread._bootstrap (threading.py:1002);Thread.run (threading.py:982)"
TASK = f"ExecTask._run ({ROOT}/genomz/runtime/task.py:149)"
RAW = "\n".join([
    # a codel calling numpy: numpy's frame is the codel's time
    f"{BOOT};{TASK};physics_cycle (codels/twin/codels.py:94);solve (/x/site-packages/numpy/linalg/_linalg.py:362) 7",
    # waiting for the next tick in the clock link
    f"{BOOT};{TASK};LockstepClock.wait_until (genomz/runtime/lockstep/participant.py:217);"
    f"ParticipantLink.recv (genomz/runtime/lockstep/link.py:120) 5",
    # packing a sample: the port's
    f"{BOOT};{TASK};OutPort.write ({ROOT}/genomz/runtime/ports.py:85);packb (/x/site-packages/msgpack/__init__.py:36) 3",
    f"{BOOT} 2",  # Python, none of it ours
    " 4",  # a thread with no Python frame
    "not a sample line",
])


def test_samples_go_to_the_innermost_project_frame_s_layer(tmp_path):
    raw = tmp_path / "twin.raw"
    raw.write_text(RAW + "\n")
    layers, functions = read_raw(raw)
    assert dict(layers) == {"codels and twin": 7, "lockstep clock": 5, "ports, serialization": 3, OTHER: 2, NATIVE: 4}
    assert functions["physics_cycle (codels/twin/codels.py)"] == 7
    assert functions["OutPort.write (genomz/runtime/ports.py)"] == 3
    assert functions["ParticipantLink.recv (genomz/runtime/lockstep/link.py)"] == 5
