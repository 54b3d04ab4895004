"""The [height, width] grid of a build."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

MAX_SAMPLES = 1_000_000  # as the admin endpoint allows


@dataclass(frozen=True)
class GridSpec:
    """Heights and widths from min to max (inclusive) at a step, metres.

    The paper's grid is the default: 1..200 mm at 1 mm, 40,000 samples.
    """

    height_min: float = 0.001
    height_max: float = 0.200
    height_step: float = 0.001
    width_min: float = 0.001
    width_max: float = 0.200
    width_step: float = 0.001

    def __post_init__(self) -> None:
        for axis in ("height", "width"):
            lo, hi, step = (getattr(self, f"{axis}_{k}") for k in ("min", "max", "step"))
            if not (np.isfinite([lo, hi, step]).all() and 0 < lo <= hi and step > 0):
                raise ValueError(
                    f"{axis}: need 0 < min <= max and step > 0, got {lo}, {hi}, {step}"
                )
            if (hi - lo) / step > 100_000:
                raise ValueError(f"{axis}: more than 100,000 grid points")
        if self.shape[0] * self.shape[1] > MAX_SAMPLES:
            raise ValueError(
                f"{self.shape[0] * self.shape[1]:,} samples; at most {MAX_SAMPLES:,} "
                "(25 times the paper's 40,000)"
            )

    @classmethod
    def with_resolution(cls, step: float, lo: float = 0.001, hi: float = 0.200) -> GridSpec:
        return cls(lo, hi, step, lo, hi, step)

    def _axis(self, lo: float, hi: float, step: float) -> np.ndarray:
        n = int(np.floor((hi - lo) / step + 1e-9)) + 1
        return np.round(lo + step * np.arange(n), 12)

    @property
    def heights(self) -> np.ndarray:
        return self._axis(self.height_min, self.height_max, self.height_step)

    @property
    def widths(self) -> np.ndarray:
        return self._axis(self.width_min, self.width_max, self.width_step)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.heights.size, self.widths.size)

    def as_dict(self) -> dict[str, Any]:
        """The stored form: {"height": [min, max, step], "width": [...]} (max = last point)."""
        h = self.heights
        w = self.widths
        return {
            "height": [float(h[0]), float(h[-1]), self.height_step],
            "width": [float(w[0]), float(w[-1]), self.width_step],
        }

    def to_params(self) -> dict[str, float]:
        return asdict(self)
