"""Each conversion of service.core.kinematics.rotations against scipy's Rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation

from service.core.kinematics.rotations import (
    about_axis,
    axis_angle_matrix,
    matrix_from_quaternion,
    quaternion_from_matrix,
    rpy_matrix,
    rpy_product,
)

RNG = np.random.default_rng(7)
ROTATIONS = Rotation.random(200, random_state=11)


@njit(cache=True)
def _about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    m = about_axis(axis[0], axis[1], axis[2], math.cos(angle), math.sin(angle))
    out = np.empty(9)
    for k in range(9):
        out[k] = m[k]
    return out.reshape(3, 3)


def _rpy_by_hand(rpy: np.ndarray) -> np.ndarray:
    """URDF's definition: roll about x, then pitch about y, then yaw about z (fixed axes)."""

    def turn(axis: int, a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        i, j = [k for k in range(3) if k != axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m if axis != 1 else m.T

    return turn(2, rpy[2]) @ turn(1, rpy[1]) @ turn(0, rpy[0])


@pytest.mark.parametrize("rpy", RNG.uniform(-math.pi, math.pi, (20, 3)).tolist())
def test_rpy_is_urdfs_fixed_axis_roll_pitch_yaw(rpy: list[float]) -> None:
    np.testing.assert_allclose(rpy_matrix(rpy), _rpy_by_hand(np.array(rpy)), atol=1e-14)
    np.testing.assert_allclose(rpy_product(rpy), _rpy_by_hand(np.array(rpy)), atol=1e-14)


def test_about_axis_and_axis_angle_are_scipys_rotvec() -> None:
    for axis, angle in zip(RNG.normal(size=(50, 3)), RNG.uniform(-4, 4, 50), strict=True):
        expected = Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()
        np.testing.assert_allclose(axis_angle_matrix(axis * 3.0, angle), expected, atol=1e-14)
        unit = axis / np.linalg.norm(axis)
        np.testing.assert_allclose(_about_axis(unit, angle), expected, atol=1e-14)


def test_matrix_from_quaternion_is_scipys() -> None:
    for r in ROTATIONS:
        got = np.array(matrix_from_quaternion(r.as_quat().tolist())).reshape(3, 3)
        np.testing.assert_allclose(got, r.as_matrix(), atol=1e-14)


def test_quaternion_from_matrix_is_scipys_with_its_sign() -> None:
    special = Rotation.from_euler("xyz", [[math.pi, 0, 0], [0, math.pi, 0], [0, 0, math.pi]])
    for r in [*ROTATIONS, *special, Rotation.identity()]:
        got = quaternion_from_matrix(r.as_matrix().ravel().tolist())
        np.testing.assert_allclose(got, Rotation.from_matrix(r.as_matrix()).as_quat(), atol=1e-14)
