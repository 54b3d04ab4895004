"""Table-set commands of ``python -m offline`` (build, tables, activate, report)."""

from __future__ import annotations

import argparse


def add_table_commands(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Filled in by the offline build."""
