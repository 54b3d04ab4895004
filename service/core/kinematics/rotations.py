"""Rotations: the one implementation of each conversion the service makes.

At the edges (packing a hand model for the kernels, placing an answer's geometry, the physics
export) scipy's :class:`~scipy.spatial.transform.Rotation` does the work. Two places cannot
call it: compiled kernels, which get :func:`about_axis` (compiled here), and the answer of
every query, which converts its wrist rotation to a quaternion and a request's quaternion to a
matrix in plain Python floats (:func:`quaternion_from_matrix`, :func:`matrix_from_quaternion`):
a scipy ``Rotation`` costs more there than building the rest of the answer. Each is tested
against scipy (``tests/core/test_rotations.py``).

Conventions: matrices act on column vectors; row-major flat 3x3 where a tuple is used;
quaternions ``[x, y, z, w]`` (ROS, scipy); URDF ``rpy`` is extrinsic roll about x, then pitch
about y, then yaw about z (``Rz·Ry·Rx``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

Matrix3 = tuple[float, float, float, float, float, float, float, float, float]  # row-major


def rpy_matrix(rpy: Sequence[float]) -> NDArray[np.float64]:
    """The 3x3 rotation of a URDF ``rpy`` (radians): ``Rz(yaw)·Ry(pitch)·Rx(roll)``."""
    return Rotation.from_euler("xyz", list(rpy)).as_matrix()


def rpy_product(rpy: Sequence[float]) -> NDArray[np.float64]:
    """:func:`rpy_matrix` as the written-out product, for the hand importer's palm frame only.

    The shipped hands' ``model.json`` (and so the digests their table sets are stored with)
    were derived with this product; scipy's result differs in the last bits, which in the
    near-zero components of a palm vector is a relative change of 1e-11 and a new digest.
    """
    (cr, cp, cy), (sr, sp, sy) = (math.cos(a) for a in rpy), (math.sin(a) for a in rpy)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_angle_matrix(axis: Sequence[float], angle: float) -> NDArray[np.float64]:
    """The 3x3 rotation by ``angle`` about ``axis`` (any non-zero length)."""
    a = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(a / np.linalg.norm(a) * angle).as_matrix()


@njit(cache=True, nogil=True, inline="always")
def about_axis(x: float, y: float, z: float, c: float, s: float) -> Matrix3:
    """Rodrigues: the rotation (row-major) about the unit axis (x, y, z) by the angle whose
    cosine and sine are ``c`` and ``s``; compiled code only (inlined into its caller)."""
    v = 1.0 - c
    return (
        c + x * x * v, x * y * v - z * s, x * z * v + y * s,
        y * x * v + z * s, c + y * y * v, y * z * v - x * s,
        z * x * v - y * s, z * y * v + x * s, c + z * z * v,
    )  # fmt: skip


def matrix_from_quaternion(quat: Sequence[float]) -> Matrix3:
    """The rotation (row-major) of a unit quaternion [x, y, z, w]."""
    x, y, z, w = quat
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


def quaternion_from_matrix(m: Sequence[float]) -> list[float]:
    """[x, y, z, w] of an orthonormal row-major 3x3 ``m``; scipy's choice of sign.

    The method of ``scipy.spatial.transform.Rotation.from_matrix``: the largest of the
    diagonal and the trace picks the numerically safe formula.
    """
    trace = m[0] + m[4] + m[8]
    decision = (m[0], m[4], m[8], trace)
    choice = max(range(len(decision)), key=decision.__getitem__)
    if choice == 3:
        q = [m[7] - m[5], m[2] - m[6], m[3] - m[1], 1 + trace]
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1 - trace + 2 * m[4 * i]
        q[j] = m[3 * j + i] + m[3 * i + j]
        q[k] = m[3 * k + i] + m[3 * i + k]
        q[3] = m[3 * k + j] - m[3 * j + k]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if norm == 0.0:  # no rotation to report
        return [0.0, 0.0, 0.0, 1.0]
    return [c / norm for c in q]


__all__ = [
    "Matrix3",
    "about_axis",
    "axis_angle_matrix",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
    "rpy_matrix",
    "rpy_product",
]
