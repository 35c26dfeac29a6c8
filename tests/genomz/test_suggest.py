"""Did-you-mean, shared by the command line and the deployment checks."""

from hypothesis import given, strategies as st

from genomz.suggest import closest

VERBS = ["GotoPosition", "GetSpeed", "SetSpeed", "Stop"]


def test_a_prefix_wins_case_aside_then_the_closest_spelling_then_nothing():
    assert closest("goto", VERBS) == "GotoPosition"
    assert closest("Get", VERBS) == "GetSpeed"  # the first that begins so, in the given order
    assert closest("StSpeed", VERBS) == "SetSpeed"
    assert closest("xyzzy", VERBS) is None
    assert closest("any", []) is None


@given(st.text(max_size=20), st.lists(st.text(max_size=20), max_size=8))
def test_the_answer_is_always_one_of_the_choices_or_none(name, choices):
    answer = closest(name, choices)
    assert answer is None or answer in choices
