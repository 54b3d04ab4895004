"""Turn a :class:`HandModel` into the canonical frames and flat arrays the kernels read.

Every hand is reduced to the paper's structure, in frames derived from its model:
- index, middle, ring: their abduction and rotation joints stay at rest, so the finger is a
  planar chain of its flexion joints (their axes must be parallel at rest). A finger's
  canonical frame has its origin at the first flexion joint, y along that joint's axis and
  z towards the fingertip; each link is a vector in the x-z plane (any length and angle),
  the tip may sit off the plane (a constant along y), and each joint's sign maps the common
  flexion angle onto its URDF angle. Where the abduction sits in the chain (LEAP's comes after
  the MCP flexion) does not matter while it stays at rest.
- thumb: the reference joint first (its axis passes through P_T-C), then one rotation or
  abduction joint, then flexion joints with parallel axes, expressed the same way in the
  rotation joint's frame.
- the fingertip sphere (centre, radius) and the fingertip's contact frame (pad normal, side,
  tip axis) in the tip link, and the wrist's base rotation R0 from the palm normal and the
  finger direction.
The equal-flexion distance relations (paper step ii) are tabulated here once per hand.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from service.core.hand.arrays import (
    C_SCAN,
    C_SIZE,
    C_STEP_I,
    C_THUMB_AXIS,
    C_THUMB_POS,
    C_THUMB_ROT,
    C_TIP_RANGES,
    C_TURN_AXIS,
    C_TURN_POS,
    C_TURN_ROT,
    C_WRIST_BASE,
    F_CENTRE,
    F_FRAME,
    F_ORIGIN,
    F_SIGN,
    F_SIZE,
    F_TIP_CENTRE,
    F_TIP_FRAME,
    F_TIP_RADIUS,
    F_VEC,
    F_Y0,
    G_CENTRED,
    G_N_ON_FACE,
    G_ON_FACE,
    G_OPPOSED,
    G_SIZE,
    G_USED,
    I_COUNT,
    I_Q,
    I_SIZE,
    I_TIP,
    MAX_FLEX,
    FloatArray,
    HandArrays,
    IntArray,
)
from service.core.hand.model import (
    FingerSpec,
    HandModel,
    JointSpec,
    derived,
    joint_order,
    link_names,
    load_hand,
)
from service.core.hand.roles import (
    DEFAULT_GRASP_TYPE,
    FINGER_ROLES,
    N_FINGERS,
    THUMB,
    GraspType,
    finger_name,
)
from service.core.kinematics.rotations import axis_angle_matrix, rpy_matrix
from service.core.kinematics.tree import kinematics_for, link_poses_of

# Solutions slightly outside the joint ranges are kept (they score low but let the search
# climb back into range), so tables and scans extend this far past the limits.
RANGE_MARGIN = 0.35
TABLE_SIZE = 1024  # equal-flexion table samples: interpolation error ~1e-6 rad before Newton
THUMB_SCAN = 24  # thumb flexion scan cells: roots closer than ~0.1 rad would merge
# rad: flexion axes closer than this to parallel count as parallel. LEAP's URDF rounds π/2 to
# 1.57079, which leaves its axes 9 µrad apart (fingertips within 0.6 µm of their targets).
PARALLEL_TOL = 1e-5


def _unit(v: Any) -> FloatArray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _require(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(f"hand structure not supported: {what}")


def _rest_poses(model: HandModel, q: dict[str, float]) -> dict[str, FloatArray]:
    """Root-frame 4x4 pose of every link at joint angles ``q`` (numpy; set-up only)."""
    poses = {model.root_link: np.eye(4)}
    for j in joint_order(model):
        t = np.eye(4)
        t[:3, :3] = rpy_matrix(j.rpy)
        t[:3, 3] = j.xyz
        if j.type == "revolute":
            m = np.eye(4)
            m[:3, :3] = axis_angle_matrix(j.axis, q.get(j.name, 0.0))
            t = t @ m
        poses[j.child] = poses[j.parent] @ t
    return poses


def _equal_flexion_points(vec: FloatArray, count: int, phi: FloatArray) -> FloatArray:
    """Tip (x, z) in the canonical frame with every flexion angle equal to phi."""
    pts = np.zeros((phi.size, 2))
    for k in range(count):
        a = (k + 1) * phi
        c, s = np.cos(a), np.sin(a)
        lx, lz = vec[k]
        pts[:, 0] += lx * c + lz * s
        pts[:, 1] += lz * c - lx * s
    return pts


def _monotone_table(
    vec: FloatArray, count: int, y0: float, centre: FloatArray, lo: float, hi: float
) -> tuple[FloatArray, FloatArray] | None:
    """Tabulate distance(phi) from ``centre`` on the monotone stretch holding the range centre."""

    def distance(phi: FloatArray) -> FloatArray:
        pts = _equal_flexion_points(vec, count, phi)
        return np.sqrt(
            (pts[:, 0] - centre[0]) ** 2 + (y0 - centre[1]) ** 2 + (pts[:, 1] - centre[2]) ** 2
        )

    phi = np.linspace(lo - RANGE_MARGIN, hi + RANGE_MARGIN, 4 * TABLE_SIZE)
    d = distance(phi)
    mid = min(int(np.searchsorted(phi, 0.5 * (lo + hi))), phi.size - 2)
    # the stretch around the range centre where the distance keeps the slope it has there:
    # falling where positive angles close the finger, rising where negative ones do
    falling = np.diff(d) < 0 if d[mid + 1] < d[mid] else np.diff(d) > 0
    a = mid
    while a > 0 and falling[a - 1]:
        a -= 1
    b = mid
    while b < falling.size and falling[b]:
        b += 1
    if b - a <= 8:
        return None
    grid = np.linspace(phi[a], phi[b], TABLE_SIZE)
    dist = distance(grid)
    if dist[-1] < dist[0]:  # stored with the distance increasing
        return dist[::-1].copy(), grid[::-1].copy()
    return dist, grid


class _Flexion(NamedTuple):
    """A finger's flexion joints as a planar chain in a canonical frame."""

    q: list[int]
    sign: list[float]
    vec: FloatArray  # (count, 2)
    y0: float
    origin: FloatArray  # (3,) in the frame the poses were given in
    frame: FloatArray  # (3, 3)
    lo: float  # common canonical range of the flexion angle
    hi: float


def _flexion_chain(
    finger: FingerSpec,
    flex_joints: list[JointSpec],
    poses: dict[str, FloatArray],
    tip_point: FloatArray,
    qindex: dict[str, int],
) -> _Flexion:
    """The planar chain of ``flex_joints`` from poses at zero flexion (any common frame)."""
    where = f"finger {finger.name!r}"
    _require(0 < len(flex_joints) <= MAX_FLEX, f"{where}: 1 to {MAX_FLEX} flexion joints")
    origins = [poses[j.child][:3, 3] for j in flex_joints]
    axes = [poses[j.child][:3, :3] @ _unit(j.axis) for j in flex_joints]
    y = axes[0]
    signs = []
    for j, a in zip(flex_joints, axes, strict=True):
        cos = float(a @ y)
        _require(
            float(np.linalg.norm(np.cross(a, y))) < PARALLEL_TOL,
            f"{where}: flexion axis of {j.name!r} is not parallel to {flex_joints[0].name!r}'s "
            "at rest",
        )
        signs.append(1.0 if cos > 0 else -1.0)
    toward = tip_point - origins[0]
    toward = toward - (toward @ y) * y
    _require(bool(np.linalg.norm(toward) > 1e-6), f"{where}: fingertip lies on its flexion axis")
    z = _unit(toward)
    x = np.cross(y, z)
    frame = np.column_stack([x, y, z])
    points = [*origins[1:], tip_point]
    vec = np.zeros((len(flex_joints), 2))
    for k, (start, end) in enumerate(zip(origins, points, strict=True)):
        d = frame.T @ (end - start)
        vec[k] = (d[0], d[2])
    y0 = float(frame.T[1] @ (tip_point - origins[0]))
    bounds = [sorted((s * j.lower, s * j.upper)) for s, j in zip(signs, flex_joints, strict=True)]
    lo = max(b[0] for b in bounds)
    hi = min(b[1] for b in bounds)
    _require(lo < hi, f"{where}: the flexion joints' ranges share no common angle")
    return _Flexion(
        q=[qindex[j.name] for j in flex_joints],
        sign=signs,
        vec=vec,
        y0=y0,
        origin=origins[0],
        frame=frame,
        lo=lo,
        hi=hi,
    )


def _tip_frame(
    finger: FingerSpec,
    last_flex: JointSpec,
    poses: dict[str, FloatArray],
    centre_root: FloatArray,
) -> FloatArray:
    """Pad normal, side and tip axis of a fingertip (columns), in its tip link's frame."""
    assert finger.tip is not None
    tip_rot = poses[finger.tip.link][:3, :3]
    joint_pose = poses[last_flex.child]
    axis = joint_pose[:3, :3] @ _unit(last_flex.axis)
    along = centre_root - joint_pose[:3, 3]
    along = _unit(along - (along @ axis) * axis)
    if finger.tip.pad is None:
        # where the tip moves as the last joint turns towards the middle of its range: a
        # finger closes further than it opens, whichever sign its URDF axis gives closing
        closing = 1.0 if last_flex.lower + last_flex.upper >= 0.0 else -1.0
        pad = closing * np.cross(axis, along)
    else:
        pad = tip_rot @ _unit(finger.tip.pad)
        pad = pad - (pad @ along) * along
        _require(bool(np.linalg.norm(pad) > 1e-6), f"finger {finger.name!r}: pad along the tip")
        pad = _unit(pad)
    side = np.cross(along, pad)
    return tip_rot.T @ np.column_stack([pad, side, along])


def grasp_row(kind: GraspType) -> IntArray:
    """HandArrays.grasp for a grasp type (columns G_*)."""
    row = np.full(G_SIZE, -1, dtype=np.int64)
    row[G_OPPOSED] = kind.opposed
    row[G_N_ON_FACE] = len(kind.on_face)
    row[G_ON_FACE : G_ON_FACE + len(kind.on_face)] = kind.on_face
    row[G_CENTRED] = int(kind.thumb_centred)
    row[G_USED : G_USED + N_FINGERS] = [int(f in kind.used) for f in range(N_FINGERS)]
    return row


def hand_arrays(model: HandModel, kind: GraspType | None = None) -> HandArrays:
    """Build (and check) the kernels' view of ``model`` for a grasp type (default: the
    paper's); ``ValueError`` names what fails."""
    kind = kind or model.grasp_type(model.grasp_type_names[0])
    opposed = kind.opposed
    names = model.actuated_joint_names
    qindex = {n: i for i, n in enumerate(names)}
    links = link_names(model)
    limits = np.array([[model.joint(n).lower, model.joint(n).upper] for n in names])
    rest_by_name = model.rest_positions()
    rest = np.array([rest_by_name[n] for n in names])
    scored = np.zeros(len(names))
    solved = np.zeros(len(names))
    for finger in model.grasping_fingers:
        if FINGER_ROLES.index(finger.role) not in kind.used:
            continue  # held at rest: neither set nor scored
        for name, function in zip(finger.joints, finger.functions, strict=True):
            scored[qindex[name]] = 1.0
            if finger.role == FINGER_ROLES[THUMB] or function == "flexion":
                solved[qindex[name]] = 1.0

    # Canonical frames are taken with every flexion at 0 and every other joint at rest.
    zero_flex = dict(rest_by_name)
    for finger in model.fingers:
        for name, function in zip(finger.joints, finger.functions, strict=True):
            if function == "flexion":
                zero_flex[name] = 0.0
    poses = _rest_poses(model, zero_flex)

    flex_count = np.zeros(N_FINGERS, dtype=np.int64)
    flex_q = np.full((N_FINGERS, MAX_FLEX), -1, dtype=np.int64)
    flex_sign = np.zeros((N_FINGERS, MAX_FLEX))
    flex_vec = np.zeros((N_FINGERS, MAX_FLEX, 2))
    flex_y0 = np.zeros(N_FINGERS)
    flex_origin = np.zeros((N_FINGERS, 3))
    flex_frame = np.tile(np.eye(3), (N_FINGERS, 1, 1))
    table_d = np.zeros((N_FINGERS, TABLE_SIZE))
    table_phi = np.zeros((N_FINGERS, TABLE_SIZE))
    centres = np.zeros((N_FINGERS, 3))
    tip_link = np.zeros(N_FINGERS, dtype=np.int64)
    tip_centre = np.zeros((N_FINGERS, 3))
    tip_radius = np.zeros(N_FINGERS)
    tip_frame = np.zeros((N_FINGERS, 3, 3))

    ref = model.joint(model.reference_joint)
    ref_pose = poses[ref.child]
    tc_root = ref_pose[:3, 3].copy()
    thumb = model.finger(FINGER_ROLES[THUMB])
    _require(
        thumb.joints[0] == model.reference_joint,
        f"the reference joint {model.reference_joint!r} must be the {finger_name(THUMB)}'s "
        "first joint",
    )
    _require(
        len(thumb.functions) >= 3
        and thumb.functions[0] != "flexion"
        and thumb.functions[1] != "flexion"
        and all(fn == "flexion" for fn in thumb.functions[2:]),
        f"finger {thumb.name!r}: the reference joint (abduction or rotation), then one rotation "
        "or abduction joint, then flexion joints",
    )
    turn = model.joint(thumb.joints[1])
    turn_pose = poses[turn.child]
    # the thumb's flexion chain, in the rotation joint's child frame
    to_turn = np.linalg.inv(turn_pose)
    thumb_poses = {name: to_turn @ pose for name, pose in poses.items()}

    for f, role in enumerate(FINGER_ROLES):
        spec = model.finger(role)
        tip = model.tip(role)
        flex_joints = [
            model.joint(n) for n, fn in zip(spec.joints, spec.functions, strict=True)
            if fn == "flexion"
        ]  # fmt: skip
        if f != THUMB:
            _require(bool(flex_joints), f"finger {spec.name!r}: no flexion joint")
        centre_root = poses[tip.link][:3, :3] @ np.asarray(tip.centre) + poses[tip.link][:3, 3]
        frame_poses = thumb_poses if f == THUMB else poses
        centre_here = centre_root if f != THUMB else (to_turn @ [*centre_root, 1.0])[:3]
        chain = _flexion_chain(spec, flex_joints, frame_poses, centre_here, qindex)
        count = len(chain.q)
        flex_count[f] = count
        flex_q[f, :count] = chain.q
        flex_sign[f, :count] = chain.sign
        flex_vec[f, :count] = chain.vec
        flex_y0[f] = chain.y0
        flex_origin[f] = chain.origin
        flex_frame[f] = chain.frame
        tip_link[f] = links.index(tip.link)
        tip_centre[f] = tip.centre
        tip_radius[f] = tip.radius
        tip_frame[f] = _tip_frame(spec, flex_joints[-1], poses, centre_root)
        if f == THUMB:
            continue
        # The opposed finger's distance is measured from P_T-C (step ii), the others' within
        # their flexion plane from their first flexion joint (step vii).
        if f == opposed:
            centre = chain.frame.T @ (tc_root - chain.origin)
        else:
            centre = np.array([0.0, chain.y0, 0.0])
        centres[f] = centre
        table = _monotone_table(chain.vec, count, chain.y0, centre, chain.lo, chain.hi)
        _require(
            table is not None,
            f"finger {spec.name!r}: equal-flexion distance is not monotone around the range centre",
        )
        assert table is not None
        table_d[f], table_phi[f] = table

    thumb_flex = [model.joint(n) for n in thumb.joints[2:]]
    thumb_bounds = [
        sorted((s * j.lower, s * j.upper))
        for s, j in zip(flex_sign[0, : len(thumb_flex)], thumb_flex, strict=True)
    ]
    thumb_lo = min(b[0] for b in thumb_bounds)
    thumb_hi = max(b[1] for b in thumb_bounds)
    turn_in_ref = np.linalg.inv(ref_pose) @ turn_pose  # at the rotation joint's zero angle
    wrist_base = _wrist_base(model)
    fingers = np.zeros((N_FINGERS, F_SIZE))
    fingers[:, F_TIP_CENTRE : F_TIP_CENTRE + 3] = tip_centre
    fingers[:, F_TIP_RADIUS] = tip_radius
    fingers[:, F_TIP_FRAME : F_TIP_FRAME + 9] = tip_frame.reshape(N_FINGERS, 9)
    fingers[:, F_SIGN : F_SIGN + MAX_FLEX] = flex_sign
    fingers[:, F_VEC : F_VEC + 2 * MAX_FLEX] = flex_vec.reshape(N_FINGERS, 2 * MAX_FLEX)
    fingers[:, F_Y0] = flex_y0
    fingers[:, F_ORIGIN : F_ORIGIN + 3] = flex_origin
    fingers[:, F_FRAME : F_FRAME + 9] = flex_frame.reshape(N_FINGERS, 9)
    fingers[:, F_CENTRE : F_CENTRE + 3] = centres
    finger_index = np.full((N_FINGERS, I_SIZE), -1, dtype=np.int64)
    finger_index[:, I_TIP] = tip_link
    finger_index[:, I_COUNT] = flex_count
    finger_index[:, I_Q : I_Q + MAX_FLEX] = flex_q
    constants = np.zeros(C_SIZE)
    # the reference joint's origin frame: undo the joint's own rest turn
    thumb_rot = ref_pose[:3, :3] @ axis_angle_matrix(ref.axis, -zero_flex[ref.name])
    turn_rot = turn_in_ref[:3, :3] @ axis_angle_matrix(turn.axis, -zero_flex[turn.name])
    constants[C_THUMB_ROT : C_THUMB_ROT + 9] = thumb_rot.ravel()
    constants[C_THUMB_POS : C_THUMB_POS + 3] = tc_root
    constants[C_THUMB_AXIS : C_THUMB_AXIS + 3] = _unit(ref.axis)
    constants[C_TURN_ROT : C_TURN_ROT + 9] = turn_rot.ravel()
    constants[C_TURN_POS : C_TURN_POS + 3] = turn_in_ref[:3, 3]
    constants[C_TURN_AXIS : C_TURN_AXIS + 3] = _unit(turn.axis)
    constants[C_SCAN : C_SCAN + 2] = [thumb_lo - RANGE_MARGIN, thumb_hi + RANGE_MARGIN]
    constants[C_WRIST_BASE : C_WRIST_BASE + 9] = wrist_base.ravel()
    constants[C_TIP_RANGES : C_TIP_RANGES + 4] = np.ravel(model.tip_ranges)
    arrays = HandArrays(
        kin=kinematics_for(model).arrays,
        limits=limits,
        scored=scored,
        solved=solved,
        rest=rest,
        fingers=fingers,
        finger_index=finger_index,
        flex_table_d=table_d,
        flex_table_phi=table_phi,
        thumb_q=np.array([qindex[thumb.joints[0]], qindex[thumb.joints[1]]], dtype=np.int64),
        constants=constants,
        grasp=grasp_row(kind),
    )
    constants[C_STEP_I : C_STEP_I + 5] = _step_i_distances(arrays)
    return arrays


def _wrist_base(model: HandModel) -> FloatArray:
    """R0: the palm faces the object (normal to O's -z), the fingers point along O's +x."""
    d = _unit(model.finger_direction)
    n = np.asarray(model.palm_normal, dtype=float)
    n = _unit(n - (n @ d) * d)
    return np.vstack([d, np.cross(-n, d), -n])


def _step_i_distances(arrays: HandArrays) -> FloatArray:
    """Step (i)'s hand constants, sampled over the joint ranges with the kernels' own FK."""
    lim = arrays.limits
    rng = np.random.default_rng(0)  # a fixed sample: the constants must not vary per process
    n = 4096
    q = np.tile(arrays.rest, (n, 1))
    thumb = [int(i) for i in arrays.thumb_q] + [
        int(i) for i in arrays.flex_q[THUMB, : arrays.flex_count[THUMB]]
    ]
    u = rng.random((n, len(thumb)))
    for k, j in enumerate(thumb):
        q[:, j] = lim[j, 0] + u[:, k] * (lim[j, 1] - lim[j, 0])
    opposed = arrays.opposed
    m = arrays.flex_q[opposed, : arrays.flex_count[opposed]]
    signs = arrays.flex_sign[opposed, : arrays.flex_count[opposed]]
    bounds = np.sort(signs[:, None] * lim[m], axis=1)
    phi = np.linspace(bounds[:, 0].max(), bounds[:, 1].min(), n)
    for j, s in zip(m, signs, strict=True):
        q[:, j] = s * phi
    rot, pos = link_poses_of(arrays.kin, q)

    def centre(f: int) -> FloatArray:
        k = arrays.tip_link[f]
        return np.einsum("nij,j->ni", rot[:, k], arrays.tip_centre[f]) + pos[:, k]

    thumb_tip = centre(THUMB)
    opposed_tip = centre(opposed)
    d_ms = np.linalg.norm(opposed_tip - arrays.thumb_pos, axis=1)
    d_ts = np.linalg.norm(thumb_tip - arrays.thumb_pos, axis=1)
    d_tm = np.linalg.norm(thumb_tip[:, None, :] - opposed_tip[None, ::64, :], axis=2)
    return np.array([d_ms.min(), d_ms.max(), d_ts.min(), d_ts.max(), d_tm.max()])


def with_limit_margin(arrays: HandArrays, margin: float) -> HandArrays:
    """The same hand with every joint and fingertip range narrowed by ``margin`` at each end.

    The offline search uses it so optima keep clear of the range bounds, where Q's kink
    attracts them; surfaces fitted to such optima then stay inside the true ranges.
    """
    if margin == 0.0:
        return arrays
    limits = arrays.limits + np.array([margin, -margin])
    tip_ranges = arrays.tip_ranges + np.array([margin, -margin])
    if (limits[:, 0] >= limits[:, 1]).any() or (tip_ranges[:, 0] >= tip_ranges[:, 1]).any():
        raise ValueError(f"limit margin {margin} rad leaves an empty range")
    constants = arrays.constants.copy()
    constants[C_TIP_RANGES : C_TIP_RANGES + 4] = tip_ranges.ravel()
    return arrays._replace(limits=limits, constants=constants)


@lru_cache(maxsize=64)
def _arrays_for_json(text: str, kind: str) -> HandArrays:
    model = HandModel.from_json(text)
    return hand_arrays(model, model.grasp_type(kind))


def arrays_for_model(model: HandModel, kind: str = DEFAULT_GRASP_TYPE) -> HandArrays:
    """Cached kernels' view of a hand model for grasp type ``kind``: on the model object
    itself (its JSON document, the key for equal models, costs too much to write for every
    optimal search), and by that document for another object of the same model."""
    return derived(model, f"_kernel_arrays_{kind}", lambda m: _arrays_for_json(m.to_json(), kind))


@lru_cache(maxsize=16)
def arrays_for(name: str, kind: str = DEFAULT_GRASP_TYPE) -> HandArrays:
    """Cached kernels' view of a shipped hand for grasp type ``kind``."""
    model = load_hand(name)
    return hand_arrays(model, model.grasp_type(kind))
