"""What a query needs in memory: shipped hand models and the active table set of each hand.

A :class:`ServedTable` is immutable; swapping the active set replaces the whole object, so a
request that already holds one finishes on it. One object's lookup (grid, feasible domain,
region, surfaces) is the core's compiled ``GraspTable.locate``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from service.core.hand_model import HandModel, available_hands, load_hand
from service.core.quality import QualityParams
from service.core.structure import HandArrays, arrays_for
from service.core.tables import GraspTable, Location

log = logging.getLogger("service.tables")


@dataclass(frozen=True)
class HandContext:
    """A shipped hand, its kernels' arrays and the per-answer constants, built once."""

    model: HandModel
    arrays: HandArrays
    joint_names: list[str]
    limits: list[tuple[float, float]]

    @property
    def name(self) -> str:
        return self.model.name


@lru_cache(maxsize=16)
def hand_context(name: str) -> HandContext:
    """The context of a shipped hand; ``KeyError`` for an unknown one."""
    model = load_hand(name)
    names = model.actuated_joint_names
    limits = [(model.joint(n).lower, model.joint(n).upper) for n in names]
    return HandContext(model, arrays_for(name), names, limits)


@lru_cache(maxsize=1)
def shipped_hands() -> frozenset[str]:
    return frozenset(available_hands())


Lookup = Location  # where one size falls (the core's type)


@dataclass(frozen=True)
class ServedTable:
    """An active table set with its hand, ready for queries."""

    table: GraspTable
    hand: HandContext
    quality: QualityParams
    grid_height: tuple[float, float]
    grid_width: tuple[float, float]
    # Per grid width, the feasible heights' span: what an ungraspable answer quotes.
    spans: tuple[np.ndarray, list[tuple[float, float] | None]]

    @property
    def version(self) -> int:
        return self.table.version

    def lookup(self, h: float, w: float) -> Location:
        return self.table.locate(h, w)

    @classmethod
    def from_table(cls, table: GraspTable) -> ServedTable:
        grid = table.grid
        return cls(
            table=table,
            hand=hand_context(table.hand),
            quality=QualityParams.from_dict(table.quality),
            grid_height=(float(grid["height"][0]), float(grid["height"][1])),
            grid_width=(float(grid["width"][0]), float(grid["width"][1])),
            spans=_height_spans(table),
        )

    def height_span(self, w: float) -> tuple[float, float] | None:
        """The feasible grid heights at the grid width nearest ``w`` (for messages), or None."""
        widths, spans = self.spans
        if not spans:
            return None
        return spans[int(np.argmin(np.abs(widths - w)))]


def _height_spans(table: GraspTable) -> tuple[np.ndarray, list[tuple[float, float] | None]]:
    """Per grid width, the lowest and highest feasible grid height (None: none is)."""
    domain: dict[str, Any] = table.domain
    try:
        widths = np.asarray(domain["widths"], dtype=float)
        heights = np.asarray(domain["heights"], dtype=float)
        spans: list[tuple[float, float] | None] = []
        for runs in domain["runs"]:
            if not runs:
                spans.append(None)
                continue
            last = int(runs[-1][0]) + int(runs[-1][1]) - 1
            spans.append((float(heights[int(runs[0][0])]), float(heights[last])))
    except (KeyError, TypeError, ValueError, IndexError):
        return np.empty(0), []
    return widths, spans
