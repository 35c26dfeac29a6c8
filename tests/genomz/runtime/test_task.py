"""Exec-task scheduling helpers: the deadline grid."""

import pytest

from genomz.runtime.task import first_deadline


@pytest.mark.parametrize("now,period,phase,expected", [
    (0.0, 0.01, 0.0, 0.0), (0.0, 0.01, 0.005, 0.005), (0.012, 0.01, 0.0, 0.02),
    (0.012, 0.01, 0.005, 0.015), (0.015, 0.01, 0.005, 0.015), (100.0031, 0.005, 0.0, 100.005),
])
def test_first_deadline_is_the_next_grid_point(now, period, phase, expected):
    assert first_deadline(now, period, phase) == pytest.approx(expected)
