"""The message as strokes: size, joined segments, pen lifts where the glyphs lift."""

import numpy as np
import pytest

from codels.supervisor.mission.font import message_strokes, stroke_length_m


def test_capitals_have_the_letter_height_and_start_at_the_origin():
    strokes = message_strokes("LAAS", 0.05)
    pts = np.vstack(strokes)
    assert pts[:, 1].min() == pytest.approx(0.0, abs=1e-12)
    assert pts[:, 1].max() == pytest.approx(0.05)
    assert pts[:, 0].min() == pytest.approx(0.0, abs=1e-12)
    assert 0.1 < pts[:, 0].max() < 0.25  # four letters about as wide as tall, with spacing


def test_glyphs_are_upright():
    (l_stroke,) = message_strokes("L", 0.1)
    np.testing.assert_allclose(l_stroke[:2], [[0.0, 0.1], [0.0, 0.0]], atol=1e-12)  # down the stem
    assert l_stroke[2, 1] == pytest.approx(0.0) and l_stroke[2, 0] > 0  # then along the baseline
    v_left, v_right = message_strokes("V", 0.1)
    assert v_left[-1, 1] == pytest.approx(0.0) and v_left[0, 1] == pytest.approx(0.1)  # the point at the bottom


def test_connected_segments_are_one_stroke():
    l_strokes = message_strokes("L", 0.1)
    assert len(l_strokes) == 1 and len(l_strokes[0]) == 3  # down, then along the baseline
    assert stroke_length_m(l_strokes[0]) == pytest.approx(0.1 + np.ptp(l_strokes[0][:, 0]))
    assert len(message_strokes("LAAS", 0.05)) < 9  # the font's raw segments, once joined


def test_each_letter_is_placed_after_the_previous_one():
    a = message_strokes("A", 0.05)
    aa = message_strokes("AA", 0.05)
    assert len(aa) == 2 * len(a)
    width = np.vstack(a)[:, 0].max()
    second = np.vstack(aa[len(a):])
    assert second[:, 0].min() > width


def test_bad_height_is_refused_and_empty_message_has_no_stroke():
    with pytest.raises(ValueError, match="letter height"):
        message_strokes("A", 0.0)
    assert message_strokes("", 0.05) == [] and message_strokes("   ", 0.05) == []
