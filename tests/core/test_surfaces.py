from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from service.core.table.surfaces import QuadraticSurface, design_matrix


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=6, max_size=6))
def test_recovers_an_exact_quadratic(alpha: list[float]) -> None:
    rng = np.random.default_rng(0)
    X = rng.uniform(0.001, 0.2, (50, 2))
    y = design_matrix(X[:, 0], X[:, 1]) @ np.array(alpha)
    fit = QuadraticSurface().fit(X, y)
    np.testing.assert_allclose(fit.coef_, alpha, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fit.predict(X), y, atol=1e-9)


def test_matches_numpy_lstsq_on_noisy_data() -> None:
    rng = np.random.default_rng(1)
    X = rng.uniform(0.001, 0.2, (200, 2))
    y = rng.normal(size=(200, 3))
    fit = QuadraticSurface().fit(X, y)
    expected, *_ = np.linalg.lstsq(design_matrix(X[:, 0], X[:, 1]), y, rcond=None)
    np.testing.assert_allclose(fit.coef_, expected, rtol=1e-6, atol=1e-8)


def test_unidentifiable_terms_are_zero_on_one_grid_line() -> None:
    w = np.linspace(0.02, 0.08, 13)
    X = np.stack([np.full_like(w, 0.05), w], axis=1)  # a single height
    y = 1.0 + 2.0 * w + 3.0 * w**2
    fit = QuadraticSurface().fit(X, y)
    assert fit.coef_[0] == 0.0 and fit.coef_[2] == 0.0 and fit.coef_[3] == 0.0
    # so between grid lines the surface does not move with height
    np.testing.assert_allclose(fit.predict([[0.049, 0.05], [0.051, 0.05]]), 1.0 + 0.1 + 0.0075)


def test_predict_before_fit() -> None:
    with pytest.raises(RuntimeError, match="before fit"):
        QuadraticSurface().predict([[0.1, 0.1]])
