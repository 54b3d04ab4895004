"""Hands in the store: shipped ones written from the package, imported ones with their files."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from service.core.hand.model import HandModel, available_hands, load_hand, shipped_file
from service.store import db, repository
from service.store.errors import HandModelMismatch, HandNameTaken, HandNotFound
from service.store.hands import shipped_hand_files
from service.store.models import Hand

SHIPPED = "allegro_right"
NAME = "test_hand"
URDF = "<robot name='test'/>\n"
MAPPING = '{"name": "test_hand", "urdf": "folder/test.urdf"}\n'


@pytest.fixture
def url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'store.db'}"
    db.upgrade_to_head(url)
    return url


@pytest.fixture
def engine(url: str) -> Iterator[Engine]:
    engine = db.make_engine(url)
    yield engine
    engine.dispose()


@pytest.fixture
def factory(engine: Engine) -> sessionmaker[Session]:
    return db.make_session_factory(engine)


def renamed(name: str = NAME, radius: float | None = None) -> HandModel:
    """A shipped model under another name (and, given ``radius``, another thumb tip)."""
    model = dataclasses.replace(load_hand(SHIPPED), name=name)
    if radius is None:
        return model
    data = model.as_dict()
    next(f for f in data["fingers"] if f["role"] == "thumb")["tip"]["radius"] = radius
    return HandModel.from_dict(data)


def test_sync_writes_every_shipped_hand_with_its_files(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        assert repository.sync_shipped_hands(session) == available_hands()
    with factory.begin() as session:
        assert repository.sync_shipped_hands(session) == []  # nothing changed: nothing written
        assert repository.stored_hand_names(session) == available_hands()
        for name in available_hands():
            row = repository.get_hand(session, name)
            files = shipped_hand_files(name)
            assert row.shipped and row.urdf == files.urdf and row.mapping == files.mapping
            assert files.urdf_file == json.loads(files.mapping)["urdf"]
            assert repository.hand_model(row) == load_hand(name)
            assert json.loads(row.model_json) == json.loads(shipped_file(name, "model.json"))


def test_an_imported_hand_is_stored_replaced_and_listed(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
        assert repository.store_hand(session, NAME, renamed(), URDF, MAPPING)
    with factory.begin() as session:
        row = repository.get_hand(session, NAME)
        created = row.created_at
        assert (row.urdf, row.mapping, row.shipped) == (URDF, MAPPING, False)
        assert repository.hand_model(row) == renamed()
        assert not repository.store_hand(session, NAME, renamed(), URDF, MAPPING)  # same
        assert repository.store_hand(session, NAME, renamed(radius=0.013), URDF, MAPPING)
    with factory() as session:
        row = repository.get_hand(session, NAME)
        assert repository.hand_model(row).tip("thumb").radius == 0.013
        assert row.created_at == created and row.updated_at > created
        assert [h.name for h in repository.list_hands(session)] == sorted(
            [*available_hands(), NAME]
        )


def test_an_imported_hand_may_not_take_a_shipped_name(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
    model = load_hand(SHIPPED)
    with factory.begin() as session, pytest.raises(HandNameTaken, match="--name"):
        repository.store_hand(session, SHIPPED, model, URDF, MAPPING)
    with factory() as session:
        assert repository.get_hand(session, SHIPPED).urdf == shipped_hand_files(SHIPPED).urdf
    with factory.begin() as session, pytest.raises(HandNameTaken):  # even if never synced
        session.query(Hand).delete()
        repository.store_hand(session, SHIPPED, model, URDF, MAPPING)


@pytest.mark.parametrize("name", ["", "a b", "../x", ".hidden", "x" * 65, "é"])
def test_bad_names_are_refused(factory: sessionmaker[Session], name: str) -> None:
    with factory.begin() as session, pytest.raises(ValueError, match="hand name"):
        repository.store_hand(session, name, renamed(name), URDF, MAPPING)


def test_a_model_must_carry_the_name_it_is_stored_under(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session, pytest.raises(ValueError, match="named 'other'"):
        repository.store_hand(session, NAME, renamed("other"), URDF, MAPPING)


def test_load_stored_hand_by_url_and_by_session(url: str, factory: sessionmaker[Session]) -> None:
    assert repository.load_stored_hand(url, SHIPPED) == load_hand(SHIPPED)  # synced first
    with factory.begin() as session:
        repository.store_hand(session, NAME, renamed(), URDF, MAPPING)
        assert repository.load_stored_hand(session, NAME) == renamed()
    with pytest.raises(HandNotFound, match=f"unknown hand 'nobody'; stored hands: .*{NAME}"):
        repository.load_stored_hand(url, "nobody")


def test_a_stored_model_the_code_cannot_read_is_a_value_error(
    factory: sessionmaker[Session],
) -> None:
    with factory.begin() as session:
        repository.upsert_hand(session, "old_hand", json.dumps({"name": "old_hand"}))
        with pytest.raises(ValueError, match="format"):
            repository.load_stored_hand(session, "old_hand")


def test_exported_files(factory: sessionmaker[Session]) -> None:
    with factory.begin() as session:
        repository.store_hand(session, NAME, renamed(), URDF, MAPPING)
        files = repository.exported_files(session, NAME)
        assert files == {"test.urdf": URDF, f"{NAME}.mapping.json": MAPPING}  # no folder
        shipped = shipped_hand_files(SHIPPED)
        assert repository.exported_files(session, SHIPPED) == {
            shipped.urdf_file: shipped.urdf,
            f"{SHIPPED}.mapping.json": shipped.mapping,
        }
        repository.upsert_hand(session, "old_hand", "{}")
        with pytest.raises(ValueError, match="import it again"):
            repository.exported_files(session, "old_hand")
        with pytest.raises(HandNotFound):
            repository.exported_files(session, "nobody")


def test_a_replaced_model_no_longer_matches_its_earlier_sets(
    factory: sessionmaker[Session],
) -> None:
    with factory.begin() as session:
        repository.store_hand(session, NAME, renamed(), URDF, MAPPING)
        version = repository.create_table_set(session, NAME, {}, [0.01], [0.01])
        repository.store_hand(session, NAME, renamed(radius=0.02), URDF, MAPPING)
        table_set = repository.get_table_set(session, version)
        stored = repository.get_hand(session, NAME).model_json
        with pytest.raises(HandModelMismatch, match=f"another '{NAME}' model"):
            repository.check_hand_model(table_set, stored)


def test_a_hand_the_package_no_longer_ships_becomes_imported(
    factory: sessionmaker[Session],
) -> None:
    with factory.begin() as session:
        repository.store_hand(session, NAME, renamed(), URDF, MAPPING, shipped=True)
        repository.sync_shipped_hands(session)
        assert not repository.get_hand(session, NAME).shipped


def test_a_set_built_before_execution_defaults_existed_is_still_served() -> None:
    """``execution`` (the postures' defaults) is not part of what a set was fitted with: a set
    whose stored model lacks it, or has other defaults, is the hand's; a changed joint is not."""
    import json
    from types import SimpleNamespace

    from service.core.hand.model import load_hand
    from service.store.errors import HandModelMismatch
    from service.store.repository import check_hand_model

    current = load_hand("allegro_right").to_json()
    old = json.loads(current)
    del old["execution"]  # as stored by builds before it existed
    other = {
        **json.loads(current),
        "execution": {"clearance": 0.02, "force": 3.0, "stiffness": 1.0},
    }

    def built_with(model: dict) -> SimpleNamespace:
        return SimpleNamespace(
            version=1, hand="allegro_right", hand_model=json.dumps(model), hand_sha256="0" * 64
        )

    for stored in (old, other):
        check_hand_model(built_with(stored), current)
    moved = json.loads(current)
    moved["joints"][0]["xyz"] = [0.0, 0.0, 0.1]
    with pytest.raises(HandModelMismatch):
        check_hand_model(built_with(moved), current)
