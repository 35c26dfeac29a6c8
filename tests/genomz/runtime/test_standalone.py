"""The runtime stands alone: hosting a component loads no recording, deployment or CLI code, and
none of the heavy libraries of the application."""

import json
import subprocess
import sys

from tests.support import PROBE, ROOT, unique_ns

HOST_AND_LIST_MODULES = """
import json, sys
from pathlib import Path
from genomz.runtime.host import ComponentHost
from genomz.runtime.loader import load_component

host = ComponentHost(load_component(sys.argv[1], Path(sys.argv[2])), ns=sys.argv[3]).start()
host.shutdown()
print(json.dumps(sorted(sys.modules)))
"""

NOT_LOADED_BY_HOSTING = ("genomz.record", "genomz.deploy", "genomz.cli", "genomz.shell", "genomz.process",
                         "mcap", "pybullet", "pinocchio", "matplotlib")


def test_hosting_a_component_loads_neither_recording_deployment_cli_nor_heavy_libraries():
    r = subprocess.run([sys.executable, "-c", HOST_AND_LIST_MODULES, PROBE, str(ROOT), unique_ns("alone")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    loaded = json.loads(r.stdout.splitlines()[-1])
    assert "genomz.runtime.host" in loaded
    assert [m for m in loaded if m.split(".")[0] in NOT_LOADED_BY_HOSTING
            or any(m == p or m.startswith(p + ".") for p in NOT_LOADED_BY_HOSTING)] == []
