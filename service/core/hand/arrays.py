"""The flat arrays a hand is to the compiled kernels: :class:`KinematicArrays` (the joint tree
and collision geometry, for the one forward kinematics) and :class:`HandArrays` (the paper's
canonical structure, which carries the former), with its columns.

:mod:`service.core.kinematics.tree` packs the first and :mod:`service.core.hand.canonical`
the second from a hand model; the kernels only read them. They all import this module, so
no kernel module imports another's types. ``TABLE_SIZE`` below is
:data:`service.core.hand.canonical.TABLE_SIZE`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from service.core.hand.roles import MAX_ON_FACE, N_FINGERS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_FLEX = 4  # flexion joints per finger the kernels hold


# Columns of HandArrays.fingers (one row per finger, FINGER_ROLES order) ...
F_TIP_CENTRE = 0  # sphere centre in the tip link, 3
F_TIP_RADIUS = 3
F_TIP_FRAME = 4  # pad normal, side, tip axis as the columns of a row-major 3x3, in the tip link
F_SIGN = 13  # URDF angle = sign · canonical flexion angle, per flexion joint (K)
F_VEC = F_SIGN + MAX_FLEX  # link k's (x, z) in the canonical frame at zero flexion (K × 2)
F_Y0 = F_VEC + 2 * MAX_FLEX  # the tip centre's canonical y (off the flexion plane)
F_ORIGIN = F_Y0 + 1  # first flexion joint; root frame (thumb: its rotation joint's frame), 3
F_FRAME = F_ORIGIN + 3  # canonical axes as the columns of a row-major 3x3, same frame
F_CENTRE = F_FRAME + 9  # point the equal-flexion distance is measured from, canonical, 3
F_SIZE = F_CENTRE + 3
# ... of HandArrays.finger_index ...
I_TIP = 0  # link index of the fingertip
I_COUNT = 1  # flexion joints of the finger
I_Q = 2  # their joint-vector indices (K), -1 past the count
I_SIZE = I_Q + MAX_FLEX
# ... and of HandArrays.constants (row-major 3x3 matrices).
C_THUMB_ROT = 0  # reference joint origin rotation in the root link
C_THUMB_POS = 9  # the reference point P_T-C in the root link
C_THUMB_AXIS = 12  # reference joint axis in its child frame
C_TURN_ROT = 15  # the thumb's rotation joint origin in the reference child frame
C_TURN_POS = 24
C_TURN_AXIS = 27  # rotation joint axis in its child frame
C_SCAN = 30  # flexion interval scanned for thumb solutions, 2
C_STEP_I = 32  # D_TC-MS min/max, D_TC-TS min/max, D_TS-MS max (step i), 5
C_WRIST_BASE = 37  # R0: the root link's axes in O at Θ_H-4 = Θ_H-5 = 0
C_TIP_RANGES = 46  # Θ_F-11 lo, hi, Θ_F-12 lo, hi
C_SIZE = 50
# ... and of HandArrays.grasp: the grasp type the arrays are for (roles.GraspType).
G_OPPOSED = 0  # the finger the thumb opposes
G_N_ON_FACE = 1  # how many fingers are set on its face
G_ON_FACE = 2  # which (MAX_ON_FACE), -1 past the count
G_CENTRED = G_ON_FACE + MAX_ON_FACE  # 1: the thumb faces the pressing fingers' mean
G_USED = G_CENTRED + 1  # 1 per finger the type uses (N_FINGERS)
G_SIZE = G_USED + N_FINGERS


class KinematicArrays(NamedTuple):
    """The compiled kernels' view of a hand's tree and collision geometry (SI units).

    L links (the root is link 0), n actuated joints, B boxes, S fingertip spheres: the
    grasping fingers' in :data:`~service.core.hand.roles.FINGER_ROLES` order, then any rest
    finger's, in model order.
    """

    link_parent: IntArray  # (L,) parent link, -1 for the root
    link_q: IntArray  # (L,) joint-vector index of the joint above the link, -1 if fixed
    link_rot: FloatArray  # (L, 3, 3) that joint's origin rotation in the parent link
    link_pos: FloatArray  # (L, 3) that joint's origin position in the parent link
    link_axis: FloatArray  # (L, 3) unit joint axis in the link's own frame, 0 if fixed
    joint_link: IntArray  # (n,) the link each actuated joint turns (its child)
    limits: FloatArray  # (n, 2) joint ranges
    box_link: IntArray  # (B,) link carrying each box
    box_rot: FloatArray  # (B, 3, 3) box axes in its link
    box_pos: FloatArray  # (B, 3) box centre in its link
    box_half: FloatArray  # (B, 3) half edge lengths
    sphere_link: IntArray  # (S,) link carrying each fingertip sphere
    sphere_centre: FloatArray  # (S, 3) sphere centre in its link
    sphere_radius: FloatArray  # (S,)


class HandArrays(NamedTuple):
    """Numeric view of a hand for the kernels (root-link-frame geometry, SI units).

    Finger rows are in :data:`~service.core.hand.roles.FINGER_ROLES` order (thumb, index,
    middle, ring); n is the number of actuated joints, K = :data:`MAX_FLEX`. The per-finger
    and thumb constants are packed into three arrays (columns ``F_*``, ``I_*``, ``C_*``):
    numba passes this tuple to every kernel call as one argument per array field, and with a
    field per constant those copies cost a large share of a configuration's solve. The
    properties below unpack them for Python.
    """

    kin: KinematicArrays  # the joint tree and collision geometry (the one forward kinematics)
    limits: FloatArray  # (n, 2) the joint ranges the solver keeps to (kin.limits: the URDF's)
    scored: FloatArray  # (n,) 1 for the joints of the grasp type's fingers (in Q_hand)
    solved: FloatArray  # (n,) 1 for the joints the solver sets (tested against their ranges)
    rest: FloatArray  # (n,) rest angles: where every joint the solver does not set stays
    fingers: FloatArray  # (fingers, F_SIZE) per-finger geometry, columns F_*
    finger_index: IntArray  # (fingers, I_SIZE) per-finger indices, columns I_*
    flex_table_d: FloatArray  # (fingers, TABLE_SIZE) equal-flexion distance, increasing
    flex_table_phi: FloatArray  # (fingers, TABLE_SIZE) matching flexion angle
    thumb_q: IntArray  # (2,) joint-vector index of the reference and the rotation joint
    constants: FloatArray  # (C_SIZE,) thumb, step (i), wrist base and fingertip ranges, C_*
    grasp: IntArray  # (G_SIZE,) the grasp type's roles, G_*

    @property
    def tip_link(self) -> IntArray:  # (fingers,)
        return self.finger_index[:, I_TIP]

    @property
    def tip_centre(self) -> FloatArray:  # (fingers, 3)
        return self.fingers[:, F_TIP_CENTRE : F_TIP_CENTRE + 3]

    @property
    def tip_radius(self) -> FloatArray:  # (fingers,)
        return self.fingers[:, F_TIP_RADIUS]

    @property
    def tip_frame(self) -> FloatArray:  # (fingers, 3, 3) columns: pad normal, side, tip axis
        return self.fingers[:, F_TIP_FRAME : F_TIP_FRAME + 9].reshape(N_FINGERS, 3, 3)

    @property
    def tip_ranges(self) -> FloatArray:  # (2, 2)
        return self.constants[C_TIP_RANGES : C_TIP_RANGES + 4].reshape(2, 2)

    @property
    def flex_count(self) -> IntArray:  # (fingers,)
        return self.finger_index[:, I_COUNT]

    @property
    def flex_q(self) -> IntArray:  # (fingers, K)
        return self.finger_index[:, I_Q : I_Q + MAX_FLEX]

    @property
    def flex_sign(self) -> FloatArray:  # (fingers, K)
        return self.fingers[:, F_SIGN : F_SIGN + MAX_FLEX]

    @property
    def flex_vec(self) -> FloatArray:  # (fingers, K, 2)
        return self.fingers[:, F_VEC : F_VEC + 2 * MAX_FLEX].reshape(N_FINGERS, MAX_FLEX, 2)

    @property
    def flex_y0(self) -> FloatArray:  # (fingers,)
        return self.fingers[:, F_Y0]

    @property
    def flex_origin(self) -> FloatArray:  # (fingers, 3)
        return self.fingers[:, F_ORIGIN : F_ORIGIN + 3]

    @property
    def flex_frame(self) -> FloatArray:  # (fingers, 3, 3) canonical axes as columns
        return self.fingers[:, F_FRAME : F_FRAME + 9].reshape(N_FINGERS, 3, 3)

    @property
    def flex_centre(self) -> FloatArray:  # (fingers, 3)
        return self.fingers[:, F_CENTRE : F_CENTRE + 3]

    @property
    def thumb_rot(self) -> FloatArray:  # (3, 3)
        return self.constants[C_THUMB_ROT : C_THUMB_ROT + 9].reshape(3, 3)

    @property
    def thumb_pos(self) -> FloatArray:  # (3,)
        return self.constants[C_THUMB_POS : C_THUMB_POS + 3]

    @property
    def thumb_axis(self) -> FloatArray:  # (3,)
        return self.constants[C_THUMB_AXIS : C_THUMB_AXIS + 3]

    @property
    def thumb_turn_rot(self) -> FloatArray:  # (3, 3)
        return self.constants[C_TURN_ROT : C_TURN_ROT + 9].reshape(3, 3)

    @property
    def thumb_turn_pos(self) -> FloatArray:  # (3,)
        return self.constants[C_TURN_POS : C_TURN_POS + 3]

    @property
    def thumb_turn_axis(self) -> FloatArray:  # (3,)
        return self.constants[C_TURN_AXIS : C_TURN_AXIS + 3]

    @property
    def thumb_scan(self) -> FloatArray:  # (2,)
        return self.constants[C_SCAN : C_SCAN + 2]

    @property
    def step_i(self) -> FloatArray:  # (5,)
        return self.constants[C_STEP_I : C_STEP_I + 5]

    @property
    def wrist_base(self) -> FloatArray:  # (3, 3)
        return self.constants[C_WRIST_BASE : C_WRIST_BASE + 9].reshape(3, 3)

    @property
    def opposed(self) -> int:
        return int(self.grasp[G_OPPOSED])

    @property
    def on_face(self) -> tuple[int, ...]:
        return tuple(int(f) for f in self.grasp[G_ON_FACE : G_ON_FACE + self.grasp[G_N_ON_FACE]])

    @property
    def used(self) -> tuple[int, ...]:  # the fingers of the grasp type, FINGER_ROLES order
        return tuple(f for f in range(N_FINGERS) if self.grasp[G_USED + f])
