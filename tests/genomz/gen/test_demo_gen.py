"""demo.gen, GenoM's demo as a GenoM3 specification hosted with codels.demo, and the
declaration ``genomz gen demo.gen --python`` writes (with codels.demo's functions in place of
its stubs) behave as components/demo.py: the demo's hosting tests
(tests/genomz/runtime/test_host.py), run against the three."""

import shutil
from pathlib import Path

import pytest

import genomz.cli
from tests.genomz.runtime.test_host import (  # noqa: F401 - collected here, against the fixture below
    test_activity_interrupted_by_another, test_activity_survives_its_client_and_result_is_fetched_by_id,
    test_attribute_set_get_and_refused_validate_leaves_ids_unchanged,
    test_bad_input_of_every_kind_gets_a_typed_error_and_state_is_intact,
    test_declared_exception_from_an_activity, test_function_and_activity_two_phase_reply,
    test_function_interrupts_and_abort_by_id,
)
from tests.support import DEMO, ROOT, hosted, unique_ns

SPECS = {
    "demo.py": (DEMO,),
    "demo.gen": ("components/demo.gen", "--codels", "codels.demo"),
    "demo.gen --python": (),
}


def generated_demo(out: Path) -> str:
    """``genomz gen components/demo.gen --python OUT``, its stubs replaced by the demo's codels."""
    assert genomz.cli.main(["gen", str(ROOT / "components" / "demo.gen"), "--python", str(out)]) == 0
    shutil.copy(ROOT / "codels" / "demo" / "codels.py", out / "codels" / "demo" / "codels.py")
    return str(out / "components" / "demo.py")


@pytest.fixture(scope="module", params=sorted(SPECS))
def demo(request, tmp_path_factory):
    spec, *options = SPECS[request.param] or (generated_demo(tmp_path_factory.mktemp("gen")),)
    ns = unique_ns("gen_demo")
    with hosted(spec, "demo", ns, *options) as (client, proxy, proc):
        yield client, proxy


def test_initial_speed_and_interface(demo):
    _, d = demo
    assert d.GetSpeed() == {"speed": 0.1}
    services = {s["name"]: s["kind"] for s in d.interface.raw["services"]}
    assert services == {"SetSpeed": "attribute", "GetSpeed": "attribute", "GotoPosition": "activity",
                        "MoveDistance": "activity", "Stop": "function", "kill": "function",
                        "abort_activity": "function", "connect_port": "function"}
    assert [p["name"] for p in d.interface.raw["ports"]] == ["Mobile", "genom_state"]
    assert d.interface.raw["tasks"][0]["period_s"] == pytest.approx(0.01)
