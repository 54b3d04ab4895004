"""Table-set files of ``python -m offline``: export a set, import one, ship the sets.

``ship`` is how the sets in ``service/tablesets/`` are made: the default build of each hand and
grasp type (the full grid with its MuJoCo checks) in a scratch store, exported, with a manifest
recording each file's SHA-256, size and the build digest of the code that made it
(``service.shipped_tables``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from service.core.hand.model import load_hand
from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.shipped_tables import MANIFEST, SHIPPED_DIR, build_digest, file_sha256
from service.store import db, repository
from service.store.errors import StoreError
from service.store.transfer import (
    TableSetFileError,
    export_table_set,
    import_table_set,
    read_table_set_file,
)


def _factory(url: str | None) -> Any:
    url = url or db.database_url_from_env()
    db.upgrade_to_head(url)
    return db.make_session_factory(db.make_engine(url))


def _cmd_export(args: argparse.Namespace) -> int:
    factory = _factory(args.database_url)
    try:
        with factory() as session:
            size = export_table_set(
                session, args.version, Path(args.out), {"build_digest": build_digest()}
            )
    except (StoreError, TableSetFileError) as exc:
        print(f"cannot export: {exc}", file=sys.stderr)
        return 2
    print(f"table set {args.version} -> {args.out} ({size} bytes)")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    factory = _factory(args.database_url)
    try:
        data = read_table_set_file(Path(args.file))
        with factory.begin() as session:
            repository.sync_shipped_hands(session)
            version = import_table_set(session, data, make_active=args.activate)
    except (StoreError, TableSetFileError) as exc:
        print(f"cannot import: {exc}", file=sys.stderr)
        return 2
    state = "active" if args.activate else "ready, not activated"
    print(f"{args.file} -> {data.hand} table set {version} ({state})")
    return 0


def shipped_file_name(hand: str, kind: str) -> str:
    return f"{hand}.npz" if kind == DEFAULT_GRASP_TYPE else f"{hand}.{kind}.npz"


def ship(
    hands: list[str], workers: int | None = None, kinds: list[str] | None = None
) -> dict[str, Any]:
    """Build each grasp type of ``kinds`` (default: every one) of each of ``hands`` as the
    server's default build does, export it into ``service/tablesets/`` and write the
    manifest; the manifest."""
    from offline.build import BuildParams, run_build

    entries = []
    digest = build_digest()
    with tempfile.TemporaryDirectory() as scratch:
        url = f"sqlite:///{scratch}/ship.db"
        factory = _factory(url)
        plan = [(h, k) for h in hands for k in load_hand(h).grasp_type_names]
        for hand, kind in [(h, k) for h, k in plan if not kinds or k in kinds]:
            params = BuildParams(hand=hand, grasp_type=kind, workers=workers)
            version, summary = run_build(params, url)
            path = SHIPPED_DIR / shipped_file_name(hand, kind)
            with factory() as session:
                size = export_table_set(session, version, path, {"build_digest": digest})
                table_set = repository.get_table_set(session, version)
                hand_sha256 = table_set.hand_sha256
            stats = summary["stats"]
            entries.append(
                {
                    "hand": hand,
                    "grasp_type": kind,
                    "file": path.name,
                    "sha256": file_sha256(path),
                    "size": size,
                    "build_digest": digest,
                    "hand_sha256": hand_sha256,
                    "summary": {
                        "n_feasible": stats["q_ratio_grid"].get("n", 0),
                        "n_regions": stats["n_regions"],
                        "physics_held_fraction": stats.get("physics_held_fraction"),
                        "params": params.as_dict() | {"workers": None},  # not in the result
                    },
                }
            )
            print(f"{hand} {kind}: {path} ({size} bytes)", flush=True)
    document = {"format": "grasp-shipped-table-sets/1", "sets": entries}
    MANIFEST.write_text(json.dumps(document, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return document


def _cmd_ship(args: argparse.Namespace) -> int:
    from service.core.hand.model import available_hands

    hands = args.hand or available_hands()
    ship(hands, args.workers, args.grasp_type)
    return 0


def add_transfer_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--database-url", help="SQLAlchemy URL (default: GRASP_DATABASE_URL)")
    export = sub.add_parser("export", parents=[common], help="write a ready table set to a file")
    export.add_argument("version", type=int)
    export.add_argument("--out", required=True, help="the file to write (.npz)")
    export.set_defaults(func=_cmd_export)
    imp = sub.add_parser("import", parents=[common], help="store a table set from a file")
    imp.add_argument("file")
    imp.add_argument(
        "--no-activate", dest="activate", action="store_false", help="store it, keep serving"
    )
    imp.set_defaults(func=_cmd_import)
    ship_cmd = sub.add_parser(
        "ship", help="build every shipped hand and write service/tablesets/ (the shipped sets)"
    )
    ship_cmd.add_argument("--hand", action="append", help="only this hand (repeatable)")
    ship_cmd.add_argument(
        "--grasp-type",
        action="append",
        choices=list(GRASP_TYPES),
        help="only this grasp type (repeatable; default: every one)",
    )
    ship_cmd.add_argument("--workers", type=int, default=None)
    ship_cmd.set_defaults(func=_cmd_ship)
