"""Turn a :class:`HandModel` into the flat arrays the compiled kernels read.

The solver relies on the paper's hand structure; this module checks a model has it and says
which part does not:
- index, middle, ring: a spread joint about local z, then three flexion joints about local y,
  every link offset along local z (the Allegro layout);
- thumb: a base joint about local ±x through the reference point P_T-C, a roll joint about
  local z, then two flexion joints about local y, offsets along local z.
It also tabulates the equal-flexion distance relations (paper step ii) once per hand.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from service.core.hand_model import FINGER_ROLES, HandModel, JointSpec, load_hand

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Solutions slightly outside the joint ranges are kept (they score low but let the search
# climb back into range), so tables and scans extend this far past the limits.
RANGE_MARGIN = 0.35
TABLE_SIZE = 1024  # equal-flexion table samples: interpolation error ~1e-6 rad before Newton
THUMB_SCAN = 24  # thumb flexion scan cells: roots closer than ~0.1 rad would merge


class HandArrays(NamedTuple):
    """Numeric view of a hand for the kernels (palm-frame geometry, SI units)."""

    link_parent: IntArray  # (L,) parent link index, -1 for the root
    link_rot: FloatArray  # (L, 3, 3) joint origin rotation in the parent link
    link_pos: FloatArray  # (L, 3) joint origin position in the parent link
    link_axis: FloatArray  # (L, 3) joint axis in the child frame
    link_q: IntArray  # (L,) index into the 16-vector of joint angles, -1 if fixed
    tip_link: IntArray  # (4,) link index of each fingertip, order T, I, M, R
    box_link: IntArray  # (B,) link of each collision box
    box_rot: FloatArray  # (B, 3, 3)
    box_pos: FloatArray  # (B, 3)
    box_half: FloatArray  # (B, 3) half edge lengths
    limits: FloatArray  # (16, 2) joint ranges
    finger_q: IntArray  # (4, 4) joint-vector index of each finger's joints, order T, I, M, R
    finger_base_rot: FloatArray  # (4, 3, 3) spread-joint origin in the palm (T row unused)
    finger_base_pos: FloatArray  # (4, 3)
    finger_len: FloatArray  # (4, 4) l0 spread→flex1, l1, l2, l3 (flex3→tip); thumb: see below
    flex_table_d: FloatArray  # (4, TABLE_SIZE) equal-flexion distance, increasing
    flex_table_phi: FloatArray  # (4, TABLE_SIZE) matching flexion angle
    flex_centre: FloatArray  # (4, 3) point the distance is measured from, flex1 frame
    thumb_rot: FloatArray  # (3, 3) reference joint origin in the palm
    thumb_pos: FloatArray  # (3,) the reference point P_T-C in the palm
    thumb_geom: FloatArray  # (8,) axis sign, p13 (3), l13, l14, l15, unused
    thumb_scan: FloatArray  # (2,) flexion interval scanned for thumb solutions
    constants: FloatArray  # (8,) tip radius, tip ranges (4), step (i) radii (see below)
    step_i: FloatArray  # (5,) D_TC-MS min/max, D_TC-TS min/max, D_TS-MS max
    wrist_base: FloatArray  # (3, 3) R0: the palm's axes in O at Θ_H-4 = Θ_H-5 = 0


def _matrix(rpy: tuple[float, float, float]) -> FloatArray:
    # URDF rpy is extrinsic roll about x, then pitch about y, then yaw about z.
    return Rotation.from_euler("xyz", rpy).as_matrix()


def _require(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(f"hand structure not supported: {what}")


def _close(a: Any, b: Any) -> bool:
    return bool(np.allclose(a, b, atol=1e-12))


def _offset_z(joint: JointSpec) -> float:
    _require(
        _close(joint.xyz[:2], (0.0, 0.0)) and _close(joint.rpy, (0, 0, 0)),
        f"{joint.name} must sit on its parent's z axis with no rotation",
    )
    return joint.xyz[2]


def _tip_joint(model: HandModel, tip_link: str) -> JointSpec:
    return next(j for j in model.joints if j.child == tip_link)


def _equal_flexion_points(lengths: FloatArray, phi: FloatArray) -> FloatArray:
    """Tip position (x, z) in the first flexion frame with all flexion angles equal to phi."""
    pts = np.zeros((phi.size, 2))
    for k, length in enumerate(lengths, start=1):
        pts[:, 0] += length * np.sin(k * phi)
        pts[:, 1] += length * np.cos(k * phi)
    return pts


def _monotone_table(
    lengths: FloatArray, centre: FloatArray, lo: float, hi: float
) -> tuple[FloatArray, FloatArray]:
    """Tabulate distance(phi) from ``centre`` on the monotone stretch holding the range centre."""
    phi = np.linspace(lo - RANGE_MARGIN, hi + RANGE_MARGIN, 4 * TABLE_SIZE)
    pts = _equal_flexion_points(lengths, phi)
    d = np.sqrt((pts[:, 0] - centre[0]) ** 2 + centre[1] ** 2 + (pts[:, 1] - centre[2]) ** 2)
    falling = np.diff(d) < 0
    mid = int(np.searchsorted(phi, 0.5 * (lo + hi)))
    a = mid
    while a > 0 and falling[a - 1]:
        a -= 1
    b = mid
    while b < falling.size and falling[b]:
        b += 1
    _require(b - a > 8, "equal-flexion distance is not monotone around the range centre")
    grid = np.linspace(phi[a], phi[b], TABLE_SIZE)
    pts = _equal_flexion_points(lengths, grid)
    dist = np.sqrt((pts[:, 0] - centre[0]) ** 2 + centre[1] ** 2 + (pts[:, 1] - centre[2]) ** 2)
    return dist[::-1].copy(), grid[::-1].copy()


def joint_order(model: HandModel) -> list[JointSpec]:
    """Joints with every parent before its children (the kernels' link order, minus the root)."""
    links = {model.root_link}
    order: list[JointSpec] = []
    pending = list(model.joints)
    while pending:
        ready = [j for j in pending if j.parent in links]
        _require(bool(ready), "the joint tree is not connected to the root link")
        for j in ready:
            links.add(j.child)
            order.append(j)
            pending.remove(j)
    return order


def link_names(model: HandModel) -> list[str]:
    """Link names in the order of the kernels' link arrays (the root first)."""
    return [model.root_link] + [j.child for j in joint_order(model)]


def hand_arrays(model: HandModel) -> HandArrays:
    """Build (and check) the kernels' view of ``model``."""
    names = model.actuated_joint_names
    _require(len(names) == 16, f"16 actuated joints expected, found {len(names)}")
    qindex = {n: i for i, n in enumerate(names)}
    order = joint_order(model)
    links = link_names(model)
    L = len(links)
    link_parent = np.full(L, -1, dtype=np.int64)
    link_rot = np.tile(np.eye(3), (L, 1, 1))
    link_pos = np.zeros((L, 3))
    link_axis = np.zeros((L, 3))
    link_q = np.full(L, -1, dtype=np.int64)
    for k, j in enumerate(order, start=1):
        link_parent[k] = links.index(j.parent)
        link_rot[k] = _matrix(j.rpy)
        link_pos[k] = j.xyz
        if j.type == "revolute":
            axis = np.asarray(j.axis, dtype=float)
            link_axis[k] = axis / np.linalg.norm(axis)
            link_q[k] = qindex[j.name]
    limits = np.array([[model.joint(n).lower, model.joint(n).upper] for n in names])

    boxes = model.boxes
    box_link = np.array([links.index(b.link) for b in boxes], dtype=np.int64)
    box_rot = np.array([_matrix(b.rpy) for b in boxes]).reshape(len(boxes), 3, 3)
    box_pos = np.array([b.xyz for b in boxes]).reshape(len(boxes), 3)
    box_half = 0.5 * np.array([b.size for b in boxes]).reshape(len(boxes), 3)

    finger_q = np.zeros((4, 4), dtype=np.int64)
    base_rot = np.tile(np.eye(3), (4, 1, 1))
    base_pos = np.zeros((4, 3))
    lengths = np.zeros((4, 4))
    table_d = np.zeros((4, TABLE_SIZE))
    table_phi = np.zeros((4, TABLE_SIZE))
    centres = np.zeros((4, 3))
    ref = model.joint(model.reference_joint)
    _require(ref.parent == model.root_link, "the reference joint must hang from the root link")
    tc_palm = np.asarray(ref.xyz, dtype=float)
    for f, role in enumerate(FINGER_ROLES):
        spec = model.finger(role)
        finger_q[f] = [qindex[n] for n in spec.joints]
        if role == "thumb":
            continue
        j7, j8, j9, j10 = (model.joint(n) for n in spec.joints)
        _require(j7.parent == model.root_link, f"{role}: spread joint must hang from the palm")
        _require(_close(j7.axis, (0, 0, 1)), f"{role}: spread axis must be local z")
        for j in (j8, j9, j10):
            _require(_close(j.axis, (0, 1, 0)), f"{role}: {j.name} must flex about local y")
        base_rot[f] = _matrix(j7.rpy)
        base_pos[f] = j7.xyz
        lengths[f] = [
            _offset_z(j8),
            _offset_z(j9),
            _offset_z(j10),
            _offset_z(_tip_joint(model, spec.tip_link)),
        ]
        lo = max(j.lower for j in (j8, j9, j10))
        hi = min(j.upper for j in (j8, j9, j10))
        p8 = base_pos[f] + base_rot[f] @ np.array([0.0, 0.0, lengths[f, 0]])
        # The middle finger's distance is measured from P_T-C (step ii), the others' from
        # their own first flexion joint (step vii).
        centre = base_rot[f].T @ (tc_palm - p8) if role == "middle" else np.zeros(3)
        centres[f] = centre
        table_d[f], table_phi[f] = _monotone_table(lengths[f, 1:], centre, lo, hi)

    t7, t8, t9, t10 = (model.joint(n) for n in model.finger("thumb").joints)
    _require(t7.name == model.reference_joint, "the thumb's base joint must be the reference")
    _require(_close(np.abs(t7.axis), (1, 0, 0)), "thumb base axis must be local ±x")
    _require(_close(t8.axis, (0, 0, 1)) and _close(t8.rpy, (0, 0, 0)), "thumb roll about z")
    for j in (t9, t10):
        _require(_close(j.axis, (0, 1, 0)), f"thumb: {j.name} must flex about local y")
    thumb_geom = np.array(
        [
            float(np.sign(t7.axis[0])),
            *t8.xyz,
            _offset_z(t9),
            _offset_z(t10),
            _offset_z(_tip_joint(model, model.finger("thumb").tip_link)),
            0.0,
        ]
    )
    thumb_scan = np.array(
        [min(t9.lower, t10.lower) - RANGE_MARGIN, max(t9.upper, t10.upper) + RANGE_MARGIN]
    )
    (lo11, hi11), (lo12, hi12) = model.tip_ranges
    constants = np.array([model.tip_radius, lo11, hi11, lo12, hi12, 0.0, 0.0, 0.0])
    arrays = HandArrays(
        link_parent=link_parent,
        link_rot=link_rot,
        link_pos=link_pos,
        link_axis=link_axis,
        link_q=link_q,
        tip_link=np.array([links.index(model.finger(r).tip_link) for r in FINGER_ROLES]),
        box_link=box_link,
        box_rot=box_rot,
        box_pos=box_pos,
        box_half=box_half,
        limits=limits,
        finger_q=finger_q,
        finger_base_rot=base_rot,
        finger_base_pos=base_pos,
        finger_len=lengths,
        flex_table_d=table_d,
        flex_table_phi=table_phi,
        flex_centre=centres,
        thumb_rot=_matrix(t7.rpy),
        thumb_pos=tc_palm,
        thumb_geom=thumb_geom,
        thumb_scan=thumb_scan,
        constants=constants,
        step_i=np.zeros(5),
        # R0 = Ry(π/2): at Θ_H-4 = Θ_H-5 = 0 the palm faces the object (-z) with the fingers
        # along +x, towards the fingers' face.
        wrist_base=Rotation.from_euler("y", np.pi / 2).as_matrix(),
    )
    return arrays._replace(step_i=_step_i_distances(arrays))


def _step_i_distances(arrays: HandArrays) -> FloatArray:
    """Step (i)'s hand constants, sampled over the joint ranges with the kernels' own FK."""
    from service.core.kernels import link_poses_batch  # kernels import this module's types

    lim = arrays.limits
    rng = np.random.default_rng(0)  # a fixed sample: the constants must not vary per process
    n = 4096
    q = np.tile(lim.mean(axis=1), (n, 1))
    t = arrays.finger_q[0]
    m = arrays.finger_q[2]
    u = rng.random((n, 4))
    for k in range(4):
        q[:, t[k]] = lim[t[k], 0] + u[:, k] * (lim[t[k], 1] - lim[t[k], 0])
    phi = np.linspace(max(lim[m[1:], 0]), min(lim[m[1:], 1]), n)
    q[:, m[0]] = 0.0
    q[:, m[1]] = q[:, m[2]] = q[:, m[3]] = phi
    poses = link_poses_batch(q, arrays)
    thumb_tip = poses[:, arrays.tip_link[0], :3, 3]
    middle_tip = poses[:, arrays.tip_link[2], :3, 3]
    d_ms = np.linalg.norm(middle_tip - arrays.thumb_pos, axis=1)
    d_ts = np.linalg.norm(thumb_tip - arrays.thumb_pos, axis=1)
    d_tm = np.linalg.norm(thumb_tip[:, None, :] - middle_tip[None, ::64, :], axis=2)
    return np.array([d_ms.min(), d_ms.max(), d_ts.min(), d_ts.max(), d_tm.max()])


def with_limit_margin(arrays: HandArrays, margin: float) -> HandArrays:
    """The same hand with every joint and fingertip range narrowed by ``margin`` at each end.

    The offline search uses it so optima keep clear of the range bounds, where Q's kink
    attracts them; surfaces fitted to such optima then stay inside the true ranges.
    """
    if margin == 0.0:
        return arrays
    limits = arrays.limits + np.array([margin, -margin])
    constants = arrays.constants.copy()
    constants[1:5] += np.array([margin, -margin, margin, -margin])
    if (limits[:, 0] >= limits[:, 1]).any() or constants[1] >= constants[2]:
        raise ValueError(f"limit margin {margin} rad leaves an empty range")
    return arrays._replace(limits=limits, constants=constants)


@lru_cache(maxsize=8)
def arrays_for(name: str) -> HandArrays:
    """Cached kernels' view of a shipped hand."""
    return hand_arrays(load_hand(name))
