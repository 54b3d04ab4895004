from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from service.core.solve.quality import QualityParams, height_quality, joint_quality, tip_quality


@pytest.mark.parametrize("fn", [joint_quality, tip_quality])
def test_centre_bounds_and_outside(fn) -> None:
    lo, hi, k = -0.2, 1.0, 10.0
    assert fn(0.4, lo, hi, k) == pytest.approx(1.0)
    assert fn(lo, lo, hi, k) == pytest.approx(0.5)
    assert fn(hi, lo, hi, k) == pytest.approx(0.5)
    assert fn(hi + 0.1, lo, hi, k) == pytest.approx(0.5 * math.exp(-1.0))
    assert fn(lo - 0.3, lo, hi, k) == pytest.approx(0.5 * math.exp(-3.0))


def test_shapes_inside_the_range() -> None:
    lo, hi = 0.0, 2.0
    # a quarter of the way from the centre to the bound
    assert joint_quality(1.25, lo, hi, 10.0) == pytest.approx(1 - 0.5 * 0.25)  # linear
    assert tip_quality(1.25, lo, hi, 10.0) == pytest.approx(1 - 0.5 * 0.25**2)  # quadratic


@given(
    lo=st.floats(-3, 3),
    width=st.floats(0.01, 3),
    decay=st.floats(0.1, 100),
)
def test_continuous_at_the_bounds(lo: float, width: float, decay: float) -> None:
    hi = lo + width
    eps = 1e-9
    for fn in (joint_quality, tip_quality):
        for bound in (lo, hi):
            inside = fn(bound + (eps if bound == lo else -eps), lo, hi, decay)
            outside = fn(bound - (eps if bound == lo else -eps), lo, hi, decay)
            assert abs(inside - outside) < 1e-6


def test_height_quality() -> None:
    assert height_quality(0.05, 0.04, 200.0) == 1.0
    assert height_quality(0.05, 0.05, 200.0) == 1.0
    assert height_quality(0.04, 0.05, 200.0) == pytest.approx(math.exp(-2.0))


def test_params_validate() -> None:
    with pytest.raises(ValueError, match="joint_decay"):
        QualityParams(joint_decay=0.0)
    with pytest.raises(ValueError, match="height_decay"):
        QualityParams(height_decay=float("nan"))
    p = QualityParams(1.0, 2.0, 3.0)
    assert QualityParams.from_dict(p.as_dict()) == p
    np.testing.assert_array_equal(p.as_array(), [1.0, 2.0, 3.0])
