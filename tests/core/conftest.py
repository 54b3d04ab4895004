from __future__ import annotations

from pathlib import Path

import pytest

from service.core.hand_model import HandModel, load_hand

SHARED_URDF = (
    Path(__file__).resolve().parents[2].parent / "shared/hands/allegro_right/allegro_right.urdf"
)


@pytest.fixture(scope="session")
def model() -> HandModel:
    return load_hand("allegro_right")


@pytest.fixture(scope="session")
def shared_urdf() -> str:
    if not SHARED_URDF.exists():
        pytest.skip(f"the public URDF is not at {SHARED_URDF}")
    return SHARED_URDF.read_text()
