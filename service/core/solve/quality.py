"""The paper's quality measure (§2.3): the compiled factor of each joint, each fingertip angle
and the allowed height, and the decay rates a build is made with. The solver's kernels and
Python callers share this one implementation of each factor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = ["QualityParams", "height_quality", "joint_quality", "tip_quality"]


@njit(cache=True, nogil=True)
def joint_quality(theta: float, lo: float, hi: float, decay: float) -> float:
    """1 at the range centre, linear to 0.5 at the bounds, 0.5·exp(-decay·excess) outside."""
    half = 0.5 * (hi - lo)
    d = abs(theta - 0.5 * (lo + hi))
    if d <= half:
        return 1.0 - 0.5 * d / half
    return 0.5 * math.exp(-decay * (d - half))


@njit(cache=True, nogil=True)
def tip_quality(theta: float, lo: float, hi: float, decay: float) -> float:
    """As :func:`joint_quality` but quadratic inside the range (the paper's fingertip rule)."""
    half = 0.5 * (hi - lo)
    d = abs(theta - 0.5 * (lo + hi))
    if d <= half:
        r = d / half
        return 1.0 - 0.5 * r * r
    return 0.5 * math.exp(-decay * (d - half))


@njit(cache=True, nogil=True)
def height_quality(allowed: float, desired: float, decay: float) -> float:
    """1 when the allowed height reaches the desired one, exp(-decay·shortfall) otherwise."""
    if allowed >= desired:
        return 1.0
    return math.exp(-decay * (desired - allowed))


@dataclass(frozen=True)
class QualityParams:
    """Decay rates of the quality factors outside their ranges; stored with every build.

    joint_decay, tip_decay: per radian beyond a range bound (0.5·exp(-k·excess)); 10/rad
    halves a joint's factor again about 4° past its bound, steep enough to keep optima inside
    and gentle enough to give the search a slope to climb back from outside.
    height_decay: per metre of missing height; 200/m gives e^-1 at 5 mm short.
    """

    joint_decay: float = 10.0
    tip_decay: float = 10.0
    height_decay: float = 200.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")

    def as_array(self) -> np.ndarray:
        return np.array([self.joint_decay, self.tip_decay, self.height_decay])

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> QualityParams:
        return cls(**{k: float(v) for k, v in data.items()})
