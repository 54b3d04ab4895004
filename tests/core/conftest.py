from __future__ import annotations

import pytest

from service.core.hand.model import HandModel, load_hand
from tests.core.hands import ALL_HANDS, SHIPPED, Hand, hand_under_test


@pytest.fixture(scope="session")
def model() -> HandModel:
    return load_hand("allegro_right")


@pytest.fixture(scope="session", params=SHIPPED)
def shipped(request: pytest.FixtureRequest) -> Hand:
    """Each shipped hand."""
    return hand_under_test(request.param)


@pytest.fixture(scope="session", params=ALL_HANDS)
def hand(request: pytest.FixtureRequest) -> Hand:
    """Each shipped hand and each hand made for the tests (tests/core/made_hands.py)."""
    return hand_under_test(request.param)
