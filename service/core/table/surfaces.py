"""The paper's second-order surfaces (§2.5) fitted by least squares."""

from __future__ import annotations

import numpy as np

from service.core.hand.arrays import FloatArray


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
        # A term the samples cannot identify (a region one or two grid lines thin) is held at
        # zero rather than left to the minimum-norm solution, which would extrapolate wildly
        # between the grid lines.
        n_h = np.unique(x[:, 0]).size
        n_w = np.unique(x[:, 1]).size
        keep = np.array([n_h >= 3, n_w >= 3, n_h >= 2 and n_w >= 2, n_h >= 2, n_w >= 2, True])
        # Heights and widths are ~0.1 m, so h² columns are ~1e-2 of the constant: scale the
        # columns before solving to keep the least-squares problem well conditioned.
        scale = np.abs(a[:, keep]).max(axis=0)
        scale[scale == 0] = 1.0
        target = np.asarray(y, dtype=float)
        coef, *_ = np.linalg.lstsq(a[:, keep] / scale, target, rcond=None)
        full = np.zeros((6, *target.shape[1:]))
        full[keep] = (coef.T / scale).T
        self.coef_ = full
        return self

    def predict(self, X: object) -> FloatArray:
        if not hasattr(self, "coef_"):
            raise RuntimeError("QuadraticSurface.predict called before fit")
        x = np.asarray(X, dtype=float).reshape(-1, 2)
        result: FloatArray = design_matrix(x[:, 0], x[:, 1]) @ self.coef_
        return result
