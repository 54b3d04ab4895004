"""Small household boxes on a table, served from the shipped table sets (every grasp type):
the objects that the four-finger grasp refused are answered by a grasp type whose fingertips
fit on their faces, checked through the hand's URDF (yourdfpy) with the table under them."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.shipped_tables import import_shipped_sets
from service.store import db, repository
from tests.api.conftest import make_settings, serve
from tests.api.test_box import check_candidate

ON_TABLE = {"normal": [0, 0, 1], "offset": 0.0}


def _standing(size: list[float]) -> dict[str, Any]:
    return {"size": size,
            "pose": {"position": [0.4, 0.0, size[2] / 2], "orientation": [0, 0, 0, 1]}}  # fmt: skip


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    url = f"sqlite:///{Path(tmp_path_factory.mktemp('household')) / 'grasp.db'}"
    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
    imported = import_shipped_sets(factory, ["allegro_right", "leap_right"])
    assert len(imported) == 6, imported  # both hands, every type: made by this code
    with serve(make_settings(url)) as c:
        yield c


@pytest.mark.parametrize(
    ("hand", "name", "size"),
    [
        ("allegro_right", "57 mm cube", [0.057, 0.057, 0.057]),
        ("allegro_right", "foam brick", [0.05, 0.075, 0.05]),
        ("allegro_right", "gelatin box", [0.028, 0.085, 0.073]),
        ("allegro_right", "18 mm die", [0.018, 0.018, 0.018]),
        ("leap_right", "16 mm die", [0.016, 0.016, 0.016]),
        ("leap_right", "foam brick", [0.05, 0.075, 0.05]),
    ],
)
def test_a_small_box_on_a_table_is_answered_on_its_faces_above_the_table(
    client: TestClient, hand: str, name: str, size: list[float]
) -> None:
    box = _standing(size)
    body = {"hand": hand, "box": box, "support": ON_TABLE, "max_candidates": 24}
    # the paper's four fingers alone do not fit on these faces
    planar = client.post("/grasp/box", json={**body, "grasp_type": "planar"})
    assert planar.status_code == 422 and planar.json()["error"] == "ungraspable", name
    r = client.post("/grasp/box", json=body)
    assert r.status_code == 200, (name, r.text)
    candidates = r.json()["candidates"]
    assert candidates, name
    for c in candidates:
        assert c["grasp_type"] == c["answer"]["grasp_type"] in {"tripod", "pinch"}
        assert c["answer"]["valid"] and c["support_clearance"] >= 0.0
        check_candidate(c, box, ON_TABLE, hand)  # on the faces, no part through the table


def test_the_allegros_fingertips_do_not_fit_a_16_mm_die_on_a_table(client: TestClient) -> None:
    """The Allegro's distal collision boxes reach below a pinch plane 1 mm under the top of a
    16 mm die, so every grasp of it goes through the table; the refusal says so."""
    body = {"hand": "allegro_right", "box": _standing([0.016] * 3), "support": ON_TABLE}
    r = client.post("/grasp/box", json=body)
    assert r.status_code == 422 and r.json()["error"] == "ungraspable", r.text
    assert "through the support plane" in r.json()["message"], r.json()
