"""Steps (i) and (viii) for a batch of objects: the optimal configuration under Q."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from service.core.hand.arrays import FloatArray, HandArrays
from service.core.hand.model import HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.search.greedy import initial_reference, search_many
from service.core.solve import layout
from service.core.solve.configurations import Configurations, as_hand_arrays, check_sizes
from service.core.solve.quality import QualityParams

# Objects per compiled call: a chunk of searches returns to Python soon (``bench/bench_core.py``
# times one search: docs/performance.md), where a signal (a build's cancel) is handled; one
# call for thousands held it far longer.
SEARCH_CHUNK = 32


@dataclass(frozen=True)
class SearchParams:
    """Greedy search settings (metres): start step, smallest step, evaluation budget.

    4 mm first steps cross the Allegro's useful P_T-C region (a few cm) in a few moves; a
    1/16 mm last step is far below the 1 mm fit threshold, so search noise never dominates
    the fit error.
    """

    first_step: float = 0.004
    last_step: float = 0.0000625
    max_evals: int = 6000

    def __post_init__(self) -> None:
        if not (0 < self.last_step <= self.first_step):
            raise ValueError("need 0 < last_step <= first_step")
        if self.max_evals < 1:
            raise ValueError("max_evals must be >= 1")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SearchParams:
        return cls(
            first_step=float(data["first_step"]),
            last_step=float(data["last_step"]),
            max_evals=int(data["max_evals"]),
        )


@dataclass(frozen=True)
class SearchResult:
    """Optimal configurations plus how the search ended for each object."""

    configurations: Configurations
    evaluations: np.ndarray  # (n,) configurations solved
    final_step: FloatArray  # (n,) step at which no neighbour improved Q


def initial_references(
    hand: HandModel | HandArrays | str, widths: object, kind: str = DEFAULT_GRASP_TYPE
) -> FloatArray:
    """Step (i)'s P_T-C (n, 3) of grasp type ``kind`` for each width."""
    arrays = as_hand_arrays(hand, kind)
    w = np.asarray(widths, dtype=float).ravel()
    out = np.empty((w.size, 3))
    for i, width in enumerate(w):
        initial_reference(arrays, float(width), out[i])
    return out


def optimal_configurations(
    hand: HandModel | HandArrays | str,
    heights: object,
    widths: object,
    params: QualityParams | None = None,
    search: SearchParams | None = None,
    starts: object | None = None,
    kind: str = DEFAULT_GRASP_TYPE,
) -> SearchResult:
    """Steps (i)+(viii) of grasp type ``kind`` for every object; ``starts`` (n, 3), NaN rows
    meaning step (i)."""
    arrays = as_hand_arrays(hand, kind)
    h, w = check_sizes(heights, widths)
    n = h.shape[0]
    s = search or SearchParams()
    if starts is None:
        start = np.full((n, 3), np.nan)
    else:
        start = np.ascontiguousarray(np.asarray(starts, dtype=float).reshape(n, 3))
    use = np.all(np.isfinite(start), axis=1)
    out = np.empty((n, layout.row_size(arrays.limits.shape[0])))
    evals = np.zeros(n, dtype=np.int64)
    final = np.zeros(n)
    start = np.where(use[:, None], start, 0.0)
    decay = (params or QualityParams()).as_array()
    for a in range(0, n, SEARCH_CHUNK):
        b = min(a + SEARCH_CHUNK, n)
        search_many(
            h[a:b],
            w[a:b],
            start[a:b],
            use[a:b],
            arrays,
            decay,
            float(s.first_step),
            float(s.last_step),
            int(s.max_evals),
            out[a:b],
            evals[a:b],
            final[a:b],
        )
    return SearchResult(Configurations(h, w, out), evals, final)
