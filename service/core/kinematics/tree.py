"""Forward kinematics of a hand model's whole URDF joint tree, compiled, and where its collision
geometry sits.

Any :class:`HandModel` (revolute and fixed joints, each placed by its URDF ``xyz``/``rpy`` with
its ``axis``) is packed once into :class:`KinematicArrays`, cached on the model object. The
compiled kernels give every link's rotation and origin in the root-link frame for a joint
vector in ``model.actuated_joint_names`` order, for one vector or a batch; the Python helpers
below place the collision boxes and fingertip spheres in any frame given the root link's pose
there (the wrist pose of an answer, in the object frame O). Nothing here depends on the paper's
finger roles beyond the order of the spheres, so a viewer or another planner can use it.

Link order: the root link first, then every joint's child with parents before children (the
order of :func:`service.core.hand.model.link_names`, which the solver's kernels share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from service.core.hand.arrays import FloatArray, IntArray, KinematicArrays
from service.core.hand.model import HandModel, derived, joint_order
from service.core.hand.roles import FINGER_ROLES
from service.core.kinematics.rotations import about_axis, rpy_matrix


@dataclass(frozen=True, eq=False)
class HandKinematics:
    """A hand's :class:`KinematicArrays` with the names that index them."""

    links: tuple[str, ...]  # (L,)
    joints: tuple[str, ...]  # (n,) actuated joints, the joint vector's order
    spheres: tuple[str, ...]  # (S,) the finger each fingertip sphere belongs to
    arrays: KinematicArrays

    def link(self, name: str) -> int:
        """Index of link ``name`` in the link arrays."""
        try:
            return self.links.index(name)
        except ValueError:
            raise KeyError(f"no link {name!r}") from None


def build_kinematics(model: HandModel) -> HandKinematics:
    """Pack ``model`` for the kernels (uncached: use :func:`kinematics_for`)."""
    joints = tuple(model.actuated_joint_names)
    qindex = {name: i for i, name in enumerate(joints)}
    order = joint_order(model)
    links = (model.root_link, *(j.child for j in order))
    index = {name: k for k, name in enumerate(links)}
    n_links = len(links)
    link_parent = np.full(n_links, -1, dtype=np.int64)
    link_q = np.full(n_links, -1, dtype=np.int64)
    link_rot = np.tile(np.eye(3), (n_links, 1, 1))
    link_pos = np.zeros((n_links, 3))
    link_axis = np.zeros((n_links, 3))
    joint_link = np.zeros(len(joints), dtype=np.int64)
    for k, j in enumerate(order, start=1):
        link_parent[k] = index[j.parent]
        link_rot[k] = rpy_matrix(j.rpy)
        link_pos[k] = j.xyz
        if j.type == "revolute":
            axis = np.asarray(j.axis, dtype=float)
            link_axis[k] = axis / np.linalg.norm(axis)
            link_q[k] = qindex[j.name]
            joint_link[qindex[j.name]] = k
    limits = np.array([[model.joint(n).lower, model.joint(n).upper] for n in joints])
    boxes = model.boxes
    tipped = [model.finger(role) for role in FINGER_ROLES]
    tipped += [f for f in model.fingers if f not in tipped and f.tip is not None]
    tips = [f.tip for f in tipped if f.tip is not None]
    arrays = KinematicArrays(
        link_parent=link_parent,
        link_q=link_q,
        link_rot=link_rot,
        link_pos=link_pos,
        link_axis=link_axis,
        joint_link=joint_link,
        limits=limits.reshape(len(joints), 2),
        box_link=np.array([index[b.link] for b in boxes], dtype=np.int64),
        box_rot=np.array([rpy_matrix(b.rpy) for b in boxes]).reshape(len(boxes), 3, 3),
        box_pos=np.array([b.xyz for b in boxes], dtype=float).reshape(len(boxes), 3),
        box_half=0.5 * np.array([b.size for b in boxes], dtype=float).reshape(len(boxes), 3),
        sphere_link=np.array([index[t.link] for t in tips], dtype=np.int64),
        sphere_centre=np.array([t.centre for t in tips], dtype=float).reshape(len(tips), 3),
        sphere_radius=np.array([t.radius for t in tips], dtype=float),
    )
    return HandKinematics(links, joints, tuple(f.name for f in tipped if f.tip), arrays)


def kinematics_for(model: HandModel) -> HandKinematics:
    """The hand's kinematics, derived once per model object (:func:`derived`)."""
    return derived(model, "_kinematics", build_kinematics)


# ------------------------------------------------------------------------------ kernels
# Each kernel takes the arrays it reads out of the tuple once: numba counts a reference (an
# atomic operation) at every ``kin.field`` it evaluates, which in a loop costs more than the
# arithmetic.
@njit(cache=True, nogil=True, inline="always")
def _link_pose(
    k: int,
    q: FloatArray,
    parent: IntArray,
    link_q: IntArray,
    link_rot: FloatArray,
    link_pos: FloatArray,
    link_axis: FloatArray,
    rot: FloatArray,
    pos: FloatArray,
) -> None:
    """Link ``k``'s pose from its parent's (already in ``rot``/``pos``): the joint origin,
    then the joint's turn about its axis (in scalars: numba would allocate a 3x3 per link)."""
    p = parent[k]
    # the parent's axes and the joint origin's, in scalars (each array read costs index
    # arithmetic), then the joint's turn
    p00, p01, p02 = rot[p, 0, 0], rot[p, 0, 1], rot[p, 0, 2]
    p10, p11, p12 = rot[p, 1, 0], rot[p, 1, 1], rot[p, 1, 2]
    p20, p21, p22 = rot[p, 2, 0], rot[p, 2, 1], rot[p, 2, 2]
    x, y, z = link_pos[k, 0], link_pos[k, 1], link_pos[k, 2]
    pos[k, 0] = pos[p, 0] + p00 * x + p01 * y + p02 * z
    pos[k, 1] = pos[p, 1] + p10 * x + p11 * y + p12 * z
    pos[k, 2] = pos[p, 2] + p20 * x + p21 * y + p22 * z
    l00, l01, l02 = link_rot[k, 0, 0], link_rot[k, 0, 1], link_rot[k, 0, 2]
    l10, l11, l12 = link_rot[k, 1, 0], link_rot[k, 1, 1], link_rot[k, 1, 2]
    l20, l21, l22 = link_rot[k, 2, 0], link_rot[k, 2, 1], link_rot[k, 2, 2]
    m00 = p00 * l00 + p01 * l10 + p02 * l20
    m01 = p00 * l01 + p01 * l11 + p02 * l21
    m02 = p00 * l02 + p01 * l12 + p02 * l22
    m10 = p10 * l00 + p11 * l10 + p12 * l20
    m11 = p10 * l01 + p11 * l11 + p12 * l21
    m12 = p10 * l02 + p11 * l12 + p12 * l22
    m20 = p20 * l00 + p21 * l10 + p22 * l20
    m21 = p20 * l01 + p21 * l11 + p22 * l21
    m22 = p20 * l02 + p21 * l12 + p22 * l22
    j = link_q[k]
    if j >= 0:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = about_axis(
            link_axis[k, 0], link_axis[k, 1], link_axis[k, 2], math.cos(q[j]), math.sin(q[j])
        )
        m00, m01, m02 = (
            m00 * r00 + m01 * r10 + m02 * r20,
            m00 * r01 + m01 * r11 + m02 * r21,
            m00 * r02 + m01 * r12 + m02 * r22,
        )
        m10, m11, m12 = (
            m10 * r00 + m11 * r10 + m12 * r20,
            m10 * r01 + m11 * r11 + m12 * r21,
            m10 * r02 + m11 * r12 + m12 * r22,
        )
        m20, m21, m22 = (
            m20 * r00 + m21 * r10 + m22 * r20,
            m20 * r01 + m21 * r11 + m22 * r21,
            m20 * r02 + m21 * r12 + m22 * r22,
        )
    rot[k, 0, 0], rot[k, 0, 1], rot[k, 0, 2] = m00, m01, m02
    rot[k, 1, 0], rot[k, 1, 1], rot[k, 1, 2] = m10, m11, m12
    rot[k, 2, 0], rot[k, 2, 1], rot[k, 2, 2] = m20, m21, m22


@njit(cache=True, nogil=True)
def link_poses(q: FloatArray, kin: KinematicArrays, rot: FloatArray, pos: FloatArray) -> None:
    """Every link's rotation ``rot`` (L, 3, 3) and origin ``pos`` (L, 3) in the root-link
    frame for the joint vector ``q`` (n,)."""
    for i in range(3):
        pos[0, i] = 0.0
        for col in range(3):
            rot[0, i, col] = 1.0 if i == col else 0.0
    # a tuple's arrays taken once: numba counts a reference at every ``kin.field`` it reads
    parent, link_q, link_rot, link_pos, link_axis = (
        kin.link_parent, kin.link_q, kin.link_rot, kin.link_pos, kin.link_axis
    )  # fmt: skip
    for k in range(1, parent.shape[0]):
        _link_pose(k, q, parent, link_q, link_rot, link_pos, link_axis, rot, pos)


@njit(cache=True, nogil=True)
def update_links(
    q: FloatArray, kin: KinematicArrays, links: IntArray, rot: FloatArray, pos: FloatArray
) -> None:
    """Recompute only ``links`` (parents first; entries < 0 end the list) after their joints
    changed; every other link's pose in ``rot``/``pos`` must be current. Moving one finger
    costs its own links, not the hand's."""
    parent, link_q, link_rot, link_pos, link_axis = (
        kin.link_parent, kin.link_q, kin.link_rot, kin.link_pos, kin.link_axis
    )  # fmt: skip
    for k in links:
        if k < 0:
            break
        _link_pose(k, q, parent, link_q, link_rot, link_pos, link_axis, rot, pos)


@njit(cache=True, nogil=True)
def pose_scratch(kin: KinematicArrays) -> tuple[FloatArray, FloatArray]:
    """Arrays for :func:`link_poses` to write (rot, pos), allocated once per batch."""
    n_links = kin.link_parent.shape[0]
    return np.zeros((n_links, 3, 3)), np.zeros((n_links, 3))


@njit(cache=True, nogil=True)
def link_poses_many(q: FloatArray, kin: KinematicArrays, rot: FloatArray, pos: FloatArray) -> None:
    """Batch of :func:`link_poses`: ``q`` (N, n) → ``rot`` (N, L, 3, 3), ``pos`` (N, L, 3)."""
    for s in range(q.shape[0]):
        link_poses(q[s], kin, rot[s], pos[s])


@njit(cache=True, nogil=True, inline="always")
def _height_of(
    rot: FloatArray, pos: FloatArray, k: int, n0: float, n1: float, n2: float
) -> tuple[float, float, float, float]:
    """The normal (n0, n1, n2) in link ``k``'s frame, and the link origin's height along it."""
    a0 = rot[k, 0, 0] * n0 + rot[k, 1, 0] * n1 + rot[k, 2, 0] * n2
    a1 = rot[k, 0, 1] * n0 + rot[k, 1, 1] * n1 + rot[k, 2, 1] * n2
    a2 = rot[k, 0, 2] * n0 + rot[k, 1, 2] * n1 + rot[k, 2, 2] * n2
    return a0, a1, a2, n0 * pos[k, 0] + n1 * pos[k, 1] + n2 * pos[k, 2]


@njit(cache=True, nogil=True, inline="always")
def lowest_along(
    kin: KinematicArrays, rot: FloatArray, pos: FloatArray, n0: float, n1: float, n2: float
) -> float:
    """The least height along the unit normal (n0, n1, n2) (root-link frame) of every
    collision box corner and fingertip sphere, the links placed in ``rot``/``pos``: a box's
    lowest corner is its centre less Σ |normal · edge| · half edge."""
    box_link, box_rot, box_pos, box_half = kin.box_link, kin.box_rot, kin.box_pos, kin.box_half
    sphere_link, centre, radius = kin.sphere_link, kin.sphere_centre, kin.sphere_radius
    low = np.inf
    for b in range(box_link.shape[0]):
        # the normal in the link's frame: the box's centre and edges are given there
        a0, a1, a2, d = _height_of(rot, pos, box_link[b], n0, n1, n2)
        d += a0 * box_pos[b, 0] + a1 * box_pos[b, 1] + a2 * box_pos[b, 2]
        for e in range(3):
            edge = a0 * box_rot[b, 0, e] + a1 * box_rot[b, 1, e] + a2 * box_rot[b, 2, e]
            d -= abs(edge) * box_half[b, e]
        low = min(low, d)
    for t in range(sphere_link.shape[0]):
        a0, a1, a2, d = _height_of(rot, pos, sphere_link[t], n0, n1, n2)
        d += a0 * centre[t, 0] + a1 * centre[t, 1] + a2 * centre[t, 2] - radius[t]
        low = min(low, d)
    return low


@njit(cache=True, nogil=True)
def lowest_above_planes(
    q: FloatArray, kin: KinematicArrays, normal: FloatArray, offset: FloatArray, out: FloatArray
) -> None:
    """Per joint vector ``q[c]`` (N, n), the least signed distance ``out[c]`` of every
    collision box corner and fingertip sphere above the plane ``normal[c] · p = offset[c]``
    (unit normals, root-link frame)."""
    n_links = kin.link_parent.shape[0]
    rot = np.empty((n_links, 3, 3))
    pos = np.empty((n_links, 3))
    for c in range(q.shape[0]):
        link_poses(q[c], kin, rot, pos)
        out[c] = lowest_along(kin, rot, pos, normal[c, 0], normal[c, 1], normal[c, 2]) - offset[c]


@njit(cache=True, nogil=True)
def point_jacobian(
    kin: KinematicArrays,
    rot: FloatArray,
    pos: FloatArray,
    link: int,
    point: FloatArray,
    joints: IntArray,
    out: FloatArray,
) -> None:
    """Positional Jacobian (3, J) in the root frame of ``point`` (3,, root frame) fixed to
    ``link``, w.r.t. the actuated ``joints`` (J,): column c is ∂point/∂q[joints[c]], the joint
    axis × (point − joint origin) for a joint above ``link``, 0 for any other (or index < 0).
    ``rot``/``pos`` are the link poses (:func:`link_poses`)."""
    joint_link, parent, axis = kin.joint_link, kin.link_parent, kin.link_axis
    for c in range(joints.shape[0]):
        out[0, c] = 0.0
        out[1, c] = 0.0
        out[2, c] = 0.0
        j = joints[c]
        if j < 0:
            continue
        k = joint_link[j]
        above = link
        while above >= 0 and above != k:
            above = parent[above]
        if above < 0:
            continue
        x, y, z = axis[k, 0], axis[k, 1], axis[k, 2]
        a0 = rot[k, 0, 0] * x + rot[k, 0, 1] * y + rot[k, 0, 2] * z
        a1 = rot[k, 1, 0] * x + rot[k, 1, 1] * y + rot[k, 1, 2] * z
        a2 = rot[k, 2, 0] * x + rot[k, 2, 1] * y + rot[k, 2, 2] * z
        d0 = point[0] - pos[k, 0]
        d1 = point[1] - pos[k, 1]
        d2 = point[2] - pos[k, 2]
        out[0, c] = a1 * d2 - a2 * d1
        out[1, c] = a2 * d0 - a0 * d2
        out[2, c] = a0 * d1 - a1 * d0


# ------------------------------------------------------------------------------ Python
def _joint_vectors(kin: HandKinematics, q: Any) -> FloatArray:
    q = np.ascontiguousarray(q, dtype=np.float64)
    n = len(kin.joints)
    if q.shape[-1:] != (n,):
        raise ValueError(f"joint vectors must have {n} angles ({', '.join(kin.joints)})")
    return q


def link_poses_of(kin: KinematicArrays, q: Any) -> tuple[FloatArray, FloatArray]:
    """Every link's rotation and origin in the root-link frame for joint vector(s) ``q``:
    (n,) gives (L, 3, 3), (L, 3); (..., n) gives (..., L, 3, 3), (..., L, 3)."""
    q = np.ascontiguousarray(q, dtype=np.float64)
    flat = q.reshape(-1, q.shape[-1])
    n_links = kin.link_parent.shape[0]
    rot = np.empty((flat.shape[0], n_links, 3, 3))
    pos = np.empty((flat.shape[0], n_links, 3))
    link_poses_many(flat, kin, rot, pos)
    return rot.reshape(*q.shape[:-1], n_links, 3, 3), pos.reshape(*q.shape[:-1], n_links, 3)


def forward_kinematics(model: HandModel, q: Any) -> tuple[FloatArray, FloatArray]:
    """:func:`link_poses_of` the model, for ``q`` in ``model.actuated_joint_names`` order:
    (n,) → (L, 3, 3), (L, 3); (..., n) → (..., L, 3, 3), (..., L, 3)."""
    kin = kinematics_for(model)
    return link_poses_of(kin.arrays, _joint_vectors(kin, q))


def lowest_above(model: HandModel, q: Any, normal: Any, offset: Any) -> FloatArray:
    """Per joint vector (``q`` (N, n)), how far the hand's lowest collision box corner or
    fingertip sphere lies above the plane ``normal · p = offset``, one plane per vector
    (unit ``normal`` (N, 3), ``offset`` (N,), in the root-link frame); negative: through it."""
    kin = kinematics_for(model)
    q = _joint_vectors(kin, q).reshape(-1, len(kin.joints))
    out = np.empty(q.shape[0])
    normal = np.ascontiguousarray(normal, dtype=np.float64).reshape(-1, 3)
    offset = np.ascontiguousarray(offset, dtype=np.float64).reshape(-1)
    lowest_above_planes(q, kin.arrays, normal, offset, out)
    return out


def in_frame(
    rot: FloatArray, pos: FloatArray, frame_rot: Any = None, frame_pos: Any = None
) -> tuple[FloatArray, FloatArray]:
    """Root-frame poses ``rot`` (..., K, 3, 3), ``pos`` (..., K, 3) in another frame where the
    root link sits at ``frame_rot`` (3, 3 or ..., 3, 3), ``frame_pos`` (3, or ..., 3); e.g. an
    answer's wrist pose, for poses in the object frame O. Either may be None (identity)."""
    if frame_rot is not None:
        m = np.asarray(frame_rot, dtype=float)[..., None, :, :]
        rot = m @ rot
        pos = (m @ pos[..., None])[..., 0]
    if frame_pos is not None:
        pos = pos + np.asarray(frame_pos, dtype=float)[..., None, :]
    return rot, pos


class CollisionGeometry(NamedTuple):
    """A hand's collision model placed in a frame: boxes (full edge lengths ``2·box_half``)
    and fingertip spheres. Leading dimensions (...) follow the joint vectors given."""

    box_link: tuple[str, ...]  # (B,)
    box_centre: FloatArray  # (..., B, 3)
    box_rot: FloatArray  # (..., B, 3, 3) box axes as columns
    box_half: FloatArray  # (B, 3)
    sphere_finger: tuple[str, ...]  # (S,)
    sphere_link: tuple[str, ...]  # (S,)
    sphere_centre: FloatArray  # (..., S, 3)
    sphere_radius: FloatArray  # (S,)


def collision_geometry(
    model: HandModel, q: Any, wrist_rot: Any = None, wrist_pos: Any = None
) -> CollisionGeometry:
    """The collision boxes and fingertip spheres for joint vector(s) ``q`` ((n,) or (N, n)),
    in the frame where the root link's pose is ``wrist_rot``/``wrist_pos`` (default: the root
    frame; (3, 3)/(3,) or one per joint vector)."""
    kin = kinematics_for(model)
    a = kin.arrays
    rot, pos = link_poses_of(a, _joint_vectors(kin, q))
    rot, pos = in_frame(rot, pos, wrist_rot, wrist_pos)
    box_frame = rot[..., a.box_link, :, :]
    sphere_frame = rot[..., a.sphere_link, :, :]
    return CollisionGeometry(
        box_link=tuple(kin.links[k] for k in a.box_link),
        box_centre=pos[..., a.box_link, :] + (box_frame @ a.box_pos[..., None])[..., 0],
        box_rot=box_frame @ a.box_rot,
        box_half=a.box_half,
        sphere_finger=kin.spheres,
        sphere_link=tuple(kin.links[k] for k in a.sphere_link),
        sphere_centre=pos[..., a.sphere_link, :]
        + (sphere_frame @ a.sphere_centre[..., None])[..., 0],
        sphere_radius=a.sphere_radius,
    )


__all__ = [
    "CollisionGeometry",
    "HandKinematics",
    "KinematicArrays",
    "build_kinematics",
    "collision_geometry",
    "forward_kinematics",
    "in_frame",
    "kinematics_for",
    "link_poses",
    "link_poses_many",
    "link_poses_of",
    "lowest_above",
    "lowest_above_planes",
    "lowest_along",
    "point_jacobian",
    "pose_scratch",
    "update_links",
]
