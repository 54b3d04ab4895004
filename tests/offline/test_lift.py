"""The lift check (offline/lift.py): a box on a table grasped by a POST /grasp/box answer,
squeezed and lifted 10 cm in MuJoCo, from the shipped table sets of the Allegro right."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from offline.lift import LiftParams, lift_check
from service.api.wire import to_wire
from service.core.box.grasps import Box, BoxRefusal, Support, box_grasps
from service.core.table.grasp_table import GraspTable
from service.shipped_tables import import_shipped_sets
from service.store import db, repository

TABLE = Support(np.array([0.0, 0.0, 1.0]), 0.0)
BOTTLE = Box(np.array([0.065, 0.098, 0.25]), np.eye(3), np.array([0.4, 0.0, 0.125]))


@pytest.fixture(scope="module")
def tables(tmp_path_factory: pytest.TempPathFactory) -> dict[str, GraspTable]:
    url = f"sqlite:///{Path(tmp_path_factory.mktemp('lift')) / 'grasp.db'}"
    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
    import_shipped_sets(factory, ["allegro_right"])
    out = {}
    with factory() as session:
        for kind, version in repository.active_versions(session, "allegro_right").items():
            out[kind] = GraspTable.from_store(
                repository.get_table_set(session, version),
                repository.load_regions(session, version),
            )
    return out


def _first(table: GraspTable, box: Box) -> dict[str, object]:
    result = box_grasps(table, box, support=TABLE, max_candidates=1)
    assert not isinstance(result, BoxRefusal), result
    return to_wire(result[0].answer)


def test_a_planar_grasp_of_a_bottles_box_lifts_it_with_the_hand(
    tables: dict[str, GraspTable],
) -> None:
    answer = _first(tables["planar"], BOTTLE)
    result = lift_check(
        tables["planar"].model, answer, BOTTLE.size, BOTTLE.rot, BOTTLE.centre, TABLE.normal,
        TABLE.offset,
    )  # fmt: skip
    assert result.held, result
    assert result.risen > 0.09  # it rose with the hand's 10 cm
    assert result.hand_clearance >= -1e-6  # the answer keeps the hand above the table


def test_fingers_that_do_not_close_leave_the_box_on_the_table(
    tables: dict[str, GraspTable],
) -> None:
    answer = _first(tables["planar"], BOTTLE)
    open_hand = dict(answer)
    pregrasp = answer["postures"]["pregrasp"]  # type: ignore[index]
    open_hand["postures"] = {"grasp": pregrasp, "squeeze": pregrasp, "pregrasp": pregrasp}
    result = lift_check(
        tables["planar"].model, open_hand, BOTTLE.size, BOTTLE.rot, BOTTLE.centre,
        TABLE.normal, TABLE.offset,
    )  # fmt: skip
    assert not result.held
    assert result.risen < 0.01
    assert "moved" in result.reason


def test_a_heavier_box_than_the_squeeze_holds_slips(tables: dict[str, GraspTable]) -> None:
    answer = _first(tables["planar"], BOTTLE)
    result = lift_check(
        tables["planar"].model, answer, BOTTLE.size, BOTTLE.rot, BOTTLE.centre, TABLE.normal,
        TABLE.offset, LiftParams(mass=5.0),
    )  # fmt: skip
    assert not result.held, result


def test_an_answer_in_the_object_frame_is_refused(tables: dict[str, GraspTable]) -> None:
    answer = _first(tables["planar"], BOTTLE)
    answer["wrist"] = {**answer["wrist"], "frame": "object"}  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="world frame"):
        lift_check(
            tables["planar"].model, answer, BOTTLE.size, BOTTLE.rot, BOTTLE.centre,
            TABLE.normal, TABLE.offset,
        )  # fmt: skip


@pytest.mark.parametrize(
    "size", [(0.057, 0.057, 0.057), (0.05, 0.075, 0.05)], ids=["57 mm cube", "foam brick"]
)
def test_a_pinch_passes_its_line_by_the_centre_so_the_lift_does_not_turn_the_box(
    tables: dict[str, GraspTable], size: tuple[float, float, float]
) -> None:
    box = Box(np.array(size), np.eye(3), np.array([0.4, 0.0, size[2] / 2]))
    answer = _first(tables["pinch"], box)
    a, b = (np.array(answer["contacts"][r]["point"]) for r in answer["roles"])  # type: ignore[index]
    u = (b - a) / np.linalg.norm(b - a)
    lever = u @ np.cross(box.centre - a, -TABLE.normal)  # the weight's lever about the line
    assert abs(lever) <= 0.005
    result = lift_check(
        tables["pinch"].model, answer, box.size, box.rot, box.centre, TABLE.normal, TABLE.offset
    )
    assert result.held, result
