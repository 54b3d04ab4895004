"""Every setting the server reads is in the README's settings table."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.settings import Settings

README = Path(__file__).resolve().parents[2] / "README.md"


@pytest.mark.parametrize("name", sorted(Settings.model_fields))
def test_setting_is_documented(name: str) -> None:
    table = [line for line in README.read_text().splitlines() if line.startswith("| `")]
    assert any(f"`{name.upper()}`" in line for line in table), f"GRASP_{name.upper()}"
