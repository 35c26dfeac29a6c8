"""Fixtures for the twin's tests: twins that are closed at the end of each test."""

import pytest

from sim.twin import Twin, TwinParams


@pytest.fixture
def make_twin():
    """make_twin(**TwinParams fields) -> a Twin, closed at the end of the test."""
    twins = []

    def make(**fields) -> Twin:
        twins.append(Twin(TwinParams(**fields)))
        return twins[-1]

    yield make
    for twin in twins:
        twin.close()
