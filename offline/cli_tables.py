"""Table-set commands of ``python -m offline``: build, tables, activate, report."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Callable
from typing import Any

from offline.cli_defaults import default_hand
from offline.extras import MissingExtra, require_figures
from offline.grid import GridSpec
from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.core.solve.quality import QualityParams
from service.logs import configure_logging
from service.store import db, repository
from service.store.errors import StoreError

log = logging.getLogger("offline.build")


def _url(args: argparse.Namespace) -> str:
    return str(args.database_url or db.database_url_from_env())


def _cmd_build(args: argparse.Namespace) -> int:
    """Build, logging as the server does (its stderr is the server's log when the server
    started it): every outcome is one record, an expected one without a traceback."""
    configure_logging()  # GRASP_LOG_FORMAT and GRASP_LOG_LEVEL, inherited from the server
    try:
        return _build(args)
    except Exception:  # a bug: one record with its traceback, not a raw dump in the log
        log.exception("build failed")
        return 1


def _build(args: argparse.Namespace) -> int:
    hand_types = [DEFAULT_GRASP_TYPE]
    if args.job_id is None:  # the server checked its jobs' hands; here, say it before a job
        try:
            model = repository.load_stored_hand(_url(args), args.hand)
            if args.grasp_type is not None:
                model.grasp_type(args.grasp_type)  # ValueError: the hand does not do it
        except (StoreError, ValueError) as exc:
            log.error("build refused", extra={"reason": str(exc), "hand": args.hand})
            return 2
        hand_types = list(model.grasp_type_names)
    from offline.build import BuildParams
    from offline.physics import PhysicsParams

    grid = GridSpec(
        args.height_min,
        args.height_max,
        args.resolution,
        args.width_min,
        args.width_max,
        args.resolution,
    )
    quality = QualityParams(args.joint_decay, args.tip_decay, args.height_decay)
    # a server's job is one set (it names the type); by hand, every type of the hand unless
    # one is named
    kinds = [args.grasp_type] if args.grasp_type else hand_types
    code = 0
    for kind in kinds:
        params = BuildParams(
            hand=args.hand,
            grasp_type=kind,
            grid=grid,
            quality=quality,
            threshold=args.threshold,
            height_margin=args.height_margin,
            limit_margin=args.limit_margin,
            workers=args.workers,
            off_grid_samples=args.off_grid_samples,
            physics=PhysicsParams(friction=args.friction, mass=args.object_mass),
            physics_samples=args.physics_samples,
            min_held_fraction=args.min_held,
        )
        code = code or _build_one(args, params)
        if code in (2, 4):  # refused or cancelled: the other types would be too
            break
    return code


def _build_one(args: argparse.Namespace, params: Any) -> int:
    from offline.build import BuildCancelled, BuildRejected, run_build

    try:
        _version, summary = run_build(params, _url(args), args.job_id, activate=args.activate)
    except BuildCancelled as exc:
        log.warning("build cancelled", extra={**_job(args), "reason": str(exc)})
        return 4
    except KeyboardInterrupt:  # Ctrl-C: run_build has ended the job cancelled
        log.warning("build cancelled", extra={**_job(args), "reason": "interrupted"})
        return 4
    except BuildRejected as exc:
        log.error("build rejected, nothing published", extra={**_job(args), "reason": str(exc)})
        return 5
    except StoreError as exc:
        log.error("build refused", extra={**_job(args), "reason": str(exc)})
        return 2
    if args.json:  # one line: whatever reads stdout (the server's log) gets no multi-line dump
        print(json.dumps(summary, default=str))
    return 0


def _job(args: argparse.Namespace) -> dict[str, str]:
    return {} if args.job_id is None else {"job": args.job_id}


def _cmd_tables(args: argparse.Namespace) -> int:
    url = _url(args)
    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    with factory.begin() as session:
        for t in repository.list_table_sets(session, args.hand):
            active = repository.active_version(session, t.hand, t.grasp_type) == t.version
            print(
                f"{t.version:5d} {t.hand:16s} {t.grasp_type:7s} {t.status:9s} "
                f"samples={t.n_samples:6d} "
                f"feasible={t.n_feasible:6d} regions={t.n_regions:4d} "
                f"{t.created_at:%Y-%m-%d %H:%M:%S}{'  ACTIVE' if active else ''}"
            )
    return 0


def _cmd_activate(args: argparse.Namespace) -> int:
    url = _url(args)
    db.upgrade_to_head(url)
    factory = db.make_session_factory(db.make_engine(url))
    try:
        with factory.begin() as session:
            table_set = repository.get_table_set(session, args.version)
            hand, kind = table_set.hand, table_set.grasp_type
            repository.sync_shipped_hands(session)
            # Served only with the stored model: a set built with another one is refused.
            model = repository.get_hand(session, hand).model_json
            previous = repository.activate(session, hand, args.version, hand_model=model)
    except StoreError as exc:
        print(f"cannot activate: {exc}", file=sys.stderr)
        return 2
    print(f"{hand} ({kind}): active table set {previous} -> {args.version}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    try:
        require_figures("python -m offline report")
    except MissingExtra as exc:
        print(f"cannot report: {exc}", file=sys.stderr)
        return 2
    from offline.report import NothingToReport, write_report

    try:
        files = write_report(_url(args), args.version, args.out)
    except (StoreError, NothingToReport) as exc:
        print(f"cannot report: {exc}", file=sys.stderr)
        return 2
    for path in files:
        print(path)
    return 0


def _number(text: str, ok: Callable[[float], bool], what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
    return value


def _positive(text: str) -> float:
    return _number(text, lambda v: v > 0, "a positive number")


def _fraction(text: str) -> float:
    return _number(text, lambda v: 0 <= v <= 1, "a fraction between 0 and 1")


def _count(text: str) -> int:
    return int(_number(text, lambda v: v >= 0 and v == int(v), "a whole number ≥ 0"))


def add_table_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--database-url", help="SQLAlchemy URL (default: GRASP_DATABASE_URL)")
    build = sub.add_parser("build", parents=[common], help="sweep, fit, validate, publish")
    build.add_argument(
        "--hand",
        default=default_hand(),
        help="a shipped or imported hand (python -m offline hand list; default: "
        "GRASP_DEFAULT_HAND)",
    )
    build.add_argument(
        "--grasp-type",
        choices=list(GRASP_TYPES),
        default=None,
        help="build only this grasp type's table set (each type has its own active set; "
        "default: every type, one set after the other; a server's job: planar)",
    )
    build.add_argument("--resolution", type=float, default=0.001, help="grid step, m")
    build.add_argument("--height-min", type=float, default=0.001)
    build.add_argument("--height-max", type=float, default=0.200)
    build.add_argument("--width-min", type=float, default=0.001)
    build.add_argument("--width-max", type=float, default=0.200)
    build.add_argument("--threshold", type=float, default=0.001, help="fit error limit, m")
    build.add_argument("--height-margin", type=float, default=0.0005, help="m, see docs")
    build.add_argument("--limit-margin", type=float, default=0.0, help="rad, see docs")
    build.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    build.add_argument("--joint-decay", type=float, default=QualityParams.joint_decay)
    build.add_argument("--tip-decay", type=float, default=QualityParams.tip_decay)
    build.add_argument("--height-decay", type=float, default=QualityParams.height_decay)
    build.add_argument("--off-grid-samples", type=int, default=200)
    build.add_argument(
        "--physics-samples",
        type=_count,
        default=400,
        help="grasps checked in MuJoCo, spread over the regions, at least one each (0: none)",
    )
    build.add_argument(
        "--min-held",
        type=_fraction,
        default=0.9,
        help="publish only if this fraction of the checked grasps held in all 6 directions",
    )
    build.add_argument("--friction", type=_positive, default=1.0, help="MuJoCo check: box friction")
    build.add_argument("--object-mass", type=_positive, default=0.1, help="MuJoCo check: box, kg")
    build.add_argument("--job-id", help="an existing queued job row to report into")
    build.add_argument(
        "--json", action="store_true", help="print the summary as one JSON line on stdout"
    )
    build.add_argument(
        "--no-activate",
        dest="activate",
        action="store_false",
        help="publish the set ready but keep serving the active one (activate it later)",
    )
    build.set_defaults(func=_cmd_build)
    tables = sub.add_parser("tables", parents=[common], help="list table sets")
    tables.add_argument("--hand", default=None)
    tables.set_defaults(func=_cmd_tables)
    activate = sub.add_parser("activate", parents=[common], help="serve an earlier set")
    activate.add_argument("version", type=int)
    activate.set_defaults(func=_cmd_activate)
    report = sub.add_parser("report", parents=[common], help="figures and JSON summary")
    report.add_argument("version", type=int)
    report.add_argument("--out", required=True, help="output folder")
    report.set_defaults(func=_cmd_report)
