"""``python -m offline``: solve one object, build table sets, list, activate, report, export
and import table sets, ship them, and import or export hands."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from offline.cli_defaults import default_hand
from offline.cli_hands import add_hand_commands
from offline.cli_tables import add_table_commands
from offline.cli_transfer import add_transfer_commands
from offline.extras import MissingExtra, require_figures
from service.api.wire import to_wire
from service.core.answer import grasp_answers
from service.core.hand.model import HandModel, available_hands, load_hand
from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.core.search.optimal import optimal_configurations
from service.core.solve.quality import QualityParams
from service.store import db
from service.store.errors import StoreError
from service.store.hands import load_stored_hand


def _positive(text: str) -> float:
    value = float(text)
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def stored_hand(name: str, database_url: str | None) -> HandModel:
    """A hand by name: a shipped one from the package, any other from the store."""
    if name in available_hands():
        return load_hand(name)
    return load_stored_hand(database_url or db.database_url_from_env(), name)


def _cmd_solve(args: argparse.Namespace) -> int:
    try:
        model = stored_hand(args.hand, args.database_url)
    except StoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    kind = args.grasp_type
    result = optimal_configurations(model, [args.height], [args.width], QualityParams(), kind=kind)
    # A plain dict: the CLI adds "search", which the /grasp answer's schema does not have.
    found = grasp_answers(model, result.configurations, method="optimal", kind=kind)[0]
    answer: dict[str, Any] = dict(to_wire(found))
    answer["search"] = {
        "evaluations": int(result.evaluations[0]),
        "final_step": float(result.final_step[0]),
    }
    if args.plot:
        try:
            require_figures("python -m offline solve --plot")
        except MissingExtra as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        from offline.plot import plot_grasp

        plot_grasp(model, result.configurations, args.plot)
    if args.json:
        print(json.dumps(answer, indent=2))
    else:
        q = answer["quality"]
        print(
            f"{args.hand} {kind} height={args.height} m width={args.width} m: Q={q['q']:.4g} "
            f"(hand {q['hand']:.3g}, fingertips {q['fingertips']:.3g}, height {q['height']:.3g}),"
            f" allowed height {answer['allowed_height']:.4f} m, valid={answer['valid']}"
        )
    if not answer["valid"]:
        print(
            f"ungraspable: no configuration found with every joint within its range and "
            f"{args.height} m of free height for width {args.width} m "
            f"(best: {answer['status']}, within_limits={answer['within_limits']}, "
            f"allowed height {answer['allowed_height']:.4f} m)",
            file=sys.stderr,
        )
        return 3
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m offline", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="optimal grasp of one object (steps i-viii)")
    solve.add_argument("--height", type=_positive, required=True, help="object height, m")
    solve.add_argument("--width", type=_positive, required=True, help="object width, m")
    solve.add_argument(
        "--hand",
        default=default_hand(),
        help="a shipped or imported hand (python -m offline hand list; default: "
        "GRASP_DEFAULT_HAND)",
    )
    solve.add_argument(
        "--grasp-type",
        choices=list(GRASP_TYPES),
        default=DEFAULT_GRASP_TYPE,
        help=f"pinch, tripod or planar (default: {DEFAULT_GRASP_TYPE}, the paper's)",
    )
    solve.add_argument("--database-url", help="where imported hands are (GRASP_DATABASE_URL)")
    solve.add_argument("--json", action="store_true", help="print the /grasp-shaped answer")
    solve.add_argument("--plot", metavar="FILE.png", help="draw hand and object (paper Fig. 10)")
    solve.set_defaults(func=_cmd_solve)
    add_table_commands(sub)
    add_hand_commands(sub)
    add_transfer_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))
