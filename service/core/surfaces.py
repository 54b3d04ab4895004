"""The paper's second-order surfaces (§2.5) fitted by least squares."""

from __future__ import annotations

import numpy as np

from service.core.structure import FloatArray

TERMS = ("h^2", "w^2", "h*w", "h", "w", "1")  # the paper's α6 … α1


def design_matrix(heights: object, widths: object) -> FloatArray:
    """(n, 6) rows [h², w², h·w, h, w, 1] (the transpose of the paper's A)."""
    h = np.asarray(heights, dtype=float).ravel()
    w = np.asarray(widths, dtype=float).ravel()
    return np.stack([h * h, w * w, h * w, h, w, np.ones_like(h)], axis=1)


class QuadraticSurface:
    """Least-squares surface z ≈ α6 h² + α5 w² + α4 h w + α3 h + α2 w + α1.

    ``fit(X, y)`` with X (n, 2) columns (height, width) and y (n,) or (n, k) for k surfaces
    sharing one design; ``coef_`` is (6,) or (6, k) in the paper's order.
    """

    coef_: FloatArray

    def fit(self, X: object, y: object) -> QuadraticSurface:
        x = np.asarray(X, dtype=float).reshape(-1, 2)
        a = design_matrix(x[:, 0], x[:, 1])
        # Heights and widths are ~0.1 m, so h² columns are ~1e-2 of the constant: scale the
        # columns before solving to keep the least-squares problem well conditioned.
        scale = np.abs(a).max(axis=0)
        scale[scale == 0] = 1.0
        coef, *_ = np.linalg.lstsq(a / scale, np.asarray(y, dtype=float), rcond=None)
        self.coef_ = (coef.T / scale).T
        return self

    def predict(self, X: object) -> FloatArray:
        if not hasattr(self, "coef_"):
            raise RuntimeError("QuadraticSurface.predict called before fit")
        x = np.asarray(X, dtype=float).reshape(-1, 2)
        result: FloatArray = design_matrix(x[:, 0], x[:, 1]) @ self.coef_
        return result
