"""Hand commands of ``python -m offline``: import a URDF with its mapping file, export, list.

``hand import URDF --mapping FILE [--name NAME]`` reads the pair as the solver will
(``service.core.hand.mapping.hand_from_files``), derives the solver's canonical frames from it
and checks it with ``service.core.search.graspable.check_graspable`` (the kinematics must fit the
paper's grasp and the thumb must oppose the middle finger at some width), and only then
stores the hand with both texts, in one transaction. Any error is one line on stderr naming
the file and the element at fault, exit code 2, and nothing is stored. ``hand export NAME`` writes
the two files back out: the URDF under the name the mapping's ``"urdf"`` field gives, the mapping
as ``<name>.mapping.json``. Every command first writes the shipped hands into the store, as a
server does at start.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from service.core.hand.model import HandModel
from service.store import db, repository
from service.store.errors import HandNameTaken, StoreError
from service.store.hands import check_hand_name
from service.store.models import Hand

EXIT_ERROR = 2


class CommandError(Exception):
    """A refusal: its message is the one line the command prints."""


def _fail(message: str) -> int:
    print(f"error: {' '.join(message.split())}", file=sys.stderr)
    return EXIT_ERROR


def _factory(args: argparse.Namespace) -> sessionmaker[Session]:
    url = str(args.database_url or db.database_url_from_env())
    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
    return factory


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CommandError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise CommandError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise CommandError(f"{path}: cannot be read ({exc.strerror})") from None


def _renamed(mapping: str, name: str) -> str:
    """The mapping text with its ``"name"`` set to ``name`` (unchanged if it has none)."""
    try:
        data = json.loads(mapping)
    except ValueError:
        return mapping
    if not isinstance(data, dict) or "name" not in data or data["name"] == name:
        return mapping
    data["name"] = name
    return json.dumps(data, indent=2) + "\n"


def checked_hand(
    urdf_path: Path, mapping_path: Path, name: str | None = None
) -> tuple[HandModel, str, str]:
    """The model of a URDF and mapping pair (named ``name`` if given) and the two texts to
    store; ``CommandError`` naming the file and element of the first problem."""
    from service.core.hand.mapping import HandImportError, hand_from_files
    from service.core.search.graspable import check_graspable

    urdf, mapping = _read(urdf_path), _read(mapping_path)
    try:
        model = hand_from_files(
            urdf, mapping, urdf_file=urdf_path.name, mapping_file=mapping_path.name
        )
    except HandImportError as exc:
        raise CommandError(str(exc)) from None
    except ValueError as exc:  # the model's own checks: its elements come from the mapping
        raise CommandError(f"{mapping_path.name}: {exc}") from None
    if name is not None and name != model.name:
        try:
            check_hand_name(name)
        except ValueError as exc:
            raise CommandError(f"--name: {exc}") from None
        model = dataclasses.replace(model, name=name)
        mapping = _renamed(mapping, name)
    else:
        try:
            check_hand_name(model.name)
        except ValueError as exc:
            raise CommandError(f"{mapping_path.name}: name: {exc}") from None
    try:
        check_graspable(model)  # the kinematics fit the solver and the thumb opposes
    except ValueError as exc:
        raise CommandError(f"{mapping_path.name}: {exc}") from None
    return model, urdf, mapping


def _cmd_import(args: argparse.Namespace) -> int:
    urdf_path, mapping_path = Path(args.urdf), Path(args.mapping)
    try:
        model, urdf, mapping = checked_hand(urdf_path, mapping_path, args.name)
        factory = _factory(args)
        with factory.begin() as session:
            before = session.get(Hand, model.name)
            earlier = None if before is None else before.model_json
            active = repository.active_version(session, model.name)
            changed = repository.store_hand(session, model.name, model, urdf, mapping)
    except CommandError as exc:
        return _fail(str(exc))
    except HandNameTaken as exc:
        return _fail(f"{mapping_path.name}: name: {exc}")
    except StoreError as exc:
        return _fail(f"{mapping_path.name}: {exc}")
    joints = len(model.actuated_joint_names)
    if not changed:
        print(f"hand {model.name!r} is already stored with these files; nothing changed")
        return 0
    verb = "imported" if earlier is None else "replaced"
    print(f"{verb} hand {model.name!r}: {joints} joints, root link {model.root_link!r}")
    if earlier is not None and json.loads(earlier) != json.loads(model.to_json()):
        if active is not None:
            print(
                f"its model changed: table set {active}, built with the earlier one, is no "
                f"longer served; build one with `python -m offline build --hand {model.name}`"
            )
    elif earlier is None:
        print(f"build its table set with `python -m offline build --hand {model.name}`")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    out = Path(args.out)
    try:
        factory = _factory(args)
        with factory() as session:
            files = repository.exported_files(session, args.name)
    except (StoreError, ValueError) as exc:
        return _fail(str(exc))
    try:
        out.mkdir(parents=True, exist_ok=True)
        for filename, text in files.items():
            path = out / filename
            path.write_text(text, encoding="utf-8")
            print(path)
    except OSError as exc:
        return _fail(f"{exc.filename or out}: cannot be written ({exc.strerror})")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    factory = _factory(args)
    with factory() as session:
        for row in repository.list_hands(session):
            active = repository.active_version(session, row.name)
            kind = "shipped" if row.shipped else "imported"
            try:
                model = repository.hand_model(row)
                what = f"joints={len(model.actuated_joint_names):3d} root={model.root_link}"
            except (ValueError, KeyError, TypeError) as exc:
                what = f"model not readable ({' '.join(str(exc).split())}); import it again"
            served = f"active={active}" if active is not None else "no table set"
            print(f"{row.name:24s} {kind:8s} {what}  {served}")
    return 0


def add_hand_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--database-url", help="SQLAlchemy URL (default: GRASP_DATABASE_URL)")
    hand = sub.add_parser("hand", help="import, export and list hands (a URDF plus a mapping file)")
    commands = hand.add_subparsers(dest="hand_command", required=True)
    do_import = commands.add_parser(
        "import",
        parents=[common],
        help="check a URDF and its mapping file (docs/hands.md) and store the hand",
    )
    do_import.add_argument("urdf", metavar="URDF", help="the hand's URDF file")
    do_import.add_argument("--mapping", required=True, metavar="FILE", help="its mapping file")
    do_import.add_argument("--name", help="store it under this name (default: the mapping's)")
    do_import.set_defaults(func=_cmd_import)
    export = commands.add_parser(
        "export", parents=[common], help="write a stored hand's URDF and mapping file"
    )
    export.add_argument("name", metavar="NAME")
    export.add_argument("--out", default=".", metavar="DIR", help="folder (default: here)")
    export.set_defaults(func=_cmd_export)
    listing = commands.add_parser("list", parents=[common], help="list the stored hands")
    listing.set_defaults(func=_cmd_list)
