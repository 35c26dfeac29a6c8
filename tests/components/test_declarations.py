"""A declaration reads like a .gen and is as light: importing one loads no physics, robot model,
plotting or recording library; the defaults it takes from the URDF are the model's."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DECLARATIONS = sorted(p.stem for p in (ROOT / "components").glob("*.py") if p.stem != "__init__")
HEAVY = ("pinocchio", "pybullet", "matplotlib", "mcap")
IMPORT_TIMEOUT_S = 120.0


def heavy_modules_after_import(module: str) -> list[str]:
    """The heavy libraries in ``sys.modules`` after importing MODULE in a fresh interpreter."""
    probe = (f"import json, sys, {module}\n"
             f"print(json.dumps([name for name in {HEAVY!r} if name in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                          timeout=IMPORT_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_every_component_has_a_declaration():
    assert {"demo", "locomotion", "arm", "force", "supervisor", "twin"} <= set(DECLARATIONS)


@pytest.mark.parametrize("name", DECLARATIONS)
def test_importing_a_declaration_loads_no_heavy_library(name):
    assert heavy_modules_after_import(f"components.{name}") == []


@pytest.fixture(scope="module")
def h2bis():
    from codels.control.model import load_h2bis
    return load_h2bis()


def test_locomotion_geometry_is_the_urdf_s(h2bis):
    from components import locomotion
    assert (locomotion.WHEEL_RADIUS_M, locomotion.HALF_AXLE_M) == (h2bis.wheel_radius, h2bis.half_axle)


def test_arm_limits_are_the_urdf_s(h2bis):
    from components import arm
    model = h2bis.model
    assert arm.Q_MIN_RAD == [float(v) for v in model.lowerPositionLimit[4:]]
    assert arm.Q_MAX_RAD == [float(v) for v in model.upperPositionLimit[4:]]
    assert arm.DQ_MAX_RADPS == [float(v) for v in model.velocityLimit[3:]]


def test_force_tool_and_pen_are_the_urdf_s(h2bis):
    from codels.force import codels as force
    from components import force as declaration
    assert (declaration.TOOL_MASS_KG, declaration.TOOL_COM_M) == force.tool_inertia(h2bis)
    assert declaration.PEN_OFFSET_M == force.pen_offset_m(h2bis)
