"""The paper's quality measure (§2.3): parameters and plain-Python access to the factors.

The factors themselves are compiled in :mod:`service.core.kinematics.kernels` so the solver
and these helpers share one implementation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from service.core.kinematics.kernels import height_quality, joint_quality, tip_quality

__all__ = ["QualityParams", "height_quality", "joint_quality", "tip_quality"]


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
