"""The mission file: Fig. 4 and Table I as data, bad files refused with messages that say where
and why, and the automaton's interpretation (which transition fires, which one the plan takes)."""

import re
from pathlib import Path

import pytest

from codels.supervisor.mission.automaton import MissionError, first_enabled, load, loads, planned_exit

FILE = Path(__file__).resolve().parents[4] / "deploy" / "missions" / "blackboard.toml"
TEXT = FILE.read_text()


@pytest.fixture(scope="module")
def mission():
    return load(FILE)


def test_the_blackboard_mission_has_fig_4s_modes_and_table_is_schemes(mission):
    assert mission.initial == "INIT"
    for name in ("INIT", "MOVE", "PREPARE", "WRITE", "NORMAL_STOP", "PREMATURE_STOP"):
        assert name in mission.modes
    table_1 = {m: (mission.modes[m].scheme, mission.modes[m].potential) for m in ("MOVE", "PREPARE", "WRITE")}
    assert table_1 == {"MOVE": ("move_to", "manipulability"), "PREPARE": ("approach", "impact"),
                       "WRITE": ("track", "board_distance")}
    assert mission.safe_mode == "PREMATURE_STOP" and mission.modes["NORMAL_STOP"].final == "normal_stop"


def test_fig_4s_switching_pattern_is_in_the_file(mission):
    edges = {(t.source, t.when, t.target) for t in mission.transitions}
    assert ("INIT", ("start",), "MOVE") in edges
    assert ("MOVE", ("deceleration_phase",), "PREPARE") in edges
    assert ("MOVE", ("unexpected_contact",), "PREMATURE_STOP") in edges
    assert ("PREPARE", ("contact", "speed_too_high"), "PREMATURE_STOP") in edges
    assert ("PREPARE", ("contact", "speed_not_too_high"), "PRESS") in edges  # PRESS then WRITE
    assert ("PREPARE", ("no_contact",), "PREMATURE_STOP") in edges
    assert ("WRITE", ("stroke_written", "message_wrote"), "RELEASE") in edges  # RELEASE then NORMAL_STOP
    put_down = [t for t in mission.transitions if t.source == "PUT_DOWN"]
    assert {t.target for t in put_down} == {"PRESS", "PREMATURE_STOP"}  # a pen put-down is a contact transition


def test_thresholds_are_derived_from_the_parameters(mission):
    q = mission.quantities()
    assert q["contact_threshold_n"] == pytest.approx(0.2 * q["force_n"])
    assert q["max_contact_speed_mps"] == pytest.approx(1.5 * q["contact_speed_mps"] + 0.003)
    assert mission.with_parameters({"force_n": 8.0}).quantities()["contact_threshold_n"] == pytest.approx(1.6)
    with pytest.raises(MissionError, match="parameters.forse_n: not a parameter"):
        mission.with_parameters({"forse_n": 8.0})


def _edited(old: str, new: str, count: int = 1) -> str:
    assert old in TEXT, old
    return TEXT.replace(old, new, count)


BAD = [
    (_edited('scheme = "move_to"', 'scheme = "moveto"'),
     r"mode\.MOVE\.scheme: unknown scheme 'moveto' \(did you mean 'move_to'\?\)"),
    (_edited('redundancy = "manipulability"', 'redundancy = "impact"'),
     r"mode\.MOVE\.redundancy: scheme move_to climbs the manipulability potential or none, not 'impact'"),
    (_edited('speed = "move_speed_mps"', 'speed = "move_sped_mps"'),
     r"mode\.MOVE\.speed: unknown quantity 'move_sped_mps' \(did you mean 'move_speed_mps'\?\)"),
    (_edited('speed = "contact_speed_mps"\n', ''), r"mode\.PREPARE\.speed: missing: scheme approach needs speed"),
    (_edited('when = ["deceleration_phase"]', 'when = ["deceleration"]'),
     r"transition\.3\.when: unknown event 'deceleration'"),
    (_edited('reason = "the sensors did not come up"\n', ''),
     r"transition\.1\.reason: missing: a transition into PREMATURE_STOP says why"),
    (_edited('signal = "sensed_s"\nabove = "duration_s"', 'signal = "sensed_s"\nabove = "duration_s"\nbelow = 1.0'),
     r"event\.start: give one threshold"),
    (_edited('signal = "sensed_s"', 'signal = "sensed"'), r"event\.start\.signal: unknown signal 'sensed'"),
    (_edited('[[transition]]\nfrom = "INIT"', '[[transitions]]\nfrom = "INIT"'),
     r"transitions: unknown key \(did you mean 'transition'\?\)"),
    (_edited('initial = "INIT"', 'initial = "START"'), r"initial: unknown mode 'START'"),
    (_edited('contact_threshold_n = { scale = 0.2, of = "force_n" }', 'contact_threshold_n = { scale = 0.2, of = "forces" }'),
     r"thresholds\.contact_threshold_n\.of: unknown parameter 'forces'"),
    (_edited('final = "normal_stop"', 'final = "normal"'), r"mode\.NORMAL_STOP\.final: unknown outcome 'normal'"),
    (TEXT.replace('from = "RELEASE"\nwhen = ["lifted", "released"]\nto = "NORMAL_STOP"',
                  'from = "RELEASE"\nwhen = ["lifted", "released"]\nto = "TRAVEL"'),
     r"mode\.NORMAL_STOP: not reachable from INIT"),
    (TEXT + '\n[mode.SPARE]\nscheme = "hold"\nduration = 1.0\n', r"mode\.SPARE: no transition leaves this mode"),
    ("name = 3 = 4", r"not TOML"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[m.split(":")[0].replace("\\", "") for _, m in BAD])
def test_a_bad_mission_file_is_refused_with_where_and_why(text, message):
    with pytest.raises(MissionError) as refused:
        loads(text, "bad.toml")
    assert str(refused.value).startswith("bad.toml: ")
    assert re.search(message, str(refused.value)), str(refused.value)


def test_a_mode_that_cannot_reach_a_normal_stop_is_refused():
    text = TEXT.replace('[[transition]]\nfrom = "RELEASE"\nwhen = ["lifted", "released"]\nto = "NORMAL_STOP"\nwindowed = true\n',
                        '[[transition]]\nfrom = "RELEASE"\nwhen = ["lifted", "released"]\nto = "NORMAL_STOP"\nwindowed = true\n'
                        '\n[[transition]]\nfrom = "INIT"\nwhen = ["start"]\nto = "LOOP"\n'
                        '\n[[transition]]\nfrom = "LOOP"\nwhen = ["pressed"]\nto = "LOOP"\n')
    text += '\n[mode.LOOP]\nscheme = "hold"\nduration = 1.0\n'
    with pytest.raises(MissionError, match=r"mode\.LOOP: no normal stop can be reached from this mode"):
        loads(text)


def test_the_first_listed_transition_that_fires_wins(mission):
    q = {**mission.quantities(), "window_end_s": 10.0, "window_start_s": 1.0}
    fast = {"normal_force_n": 2.0, "normal_speed_mps": 0.03, "time_in_mode_s": 3.0}
    slow = {**fast, "normal_speed_mps": 0.01}
    assert first_enabled(mission, "PREPARE", fast, q).target == "PREMATURE_STOP"
    assert first_enabled(mission, "PREPARE", slow, q).target == "PRESS"
    assert first_enabled(mission, "PREPARE", {**slow, "normal_force_n": 0.2}, q) is None
    late = {**slow, "normal_force_n": 0.2, "time_in_mode_s": 11.0}
    assert first_enabled(mission, "PREPARE", late, q).reason == "no contact inside the predicted window"
    assert first_enabled(mission, "PREPARE", {"time_in_mode_s": 3.0}, q) is None  # no force known: no contact


def test_the_plan_follows_the_strokes_left(mission):
    q = mission.quantities()
    assert planned_exit(mission, "WRITE", {"strokes_left": 2.0}, q).target == "LIFT"
    assert planned_exit(mission, "WRITE", {"strokes_left": 0.0}, q).target == "RELEASE"
    assert planned_exit(mission, "PREPARE", {"strokes_left": 0.0}, q).target == "PRESS"  # never the premature stop
