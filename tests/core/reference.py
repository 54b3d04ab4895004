"""Slow references to cross-check the compiled core, on yourdfpy's reading of a hand's URDF.

Link poses come from :mod:`tests.core.urdf_fk` (yourdfpy), never from the project's kinematics.
From the hand model only the declarations a URDF cannot make are taken: the finger roles, which
link carries each fingertip sphere and where, and the joints the solver holds at rest.
Frames: object frame O (docs/geometry.md); a configuration's wrist pose (R, t) maps the URDF root
link's frame into O, p_O = R p_root + t.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from service.core.hand.model import HandModel
from service.core.hand.roles import FINGER_ROLES
from tests.core.urdf_fk import UrdfBox, UrdfKinematics


def joint_cfg(names: Sequence[str], values: Sequence[float]) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


def radii(model: HandModel) -> np.ndarray:
    """(4,) fingertip sphere radii, thumb, index, middle, ring."""
    return np.array([model.tip(role).radius for role in FINGER_ROLES])


def targets(width: float, r: np.ndarray) -> np.ndarray:
    """(4, 3) fingertip-centre targets in O (index and ring: any y, shown as 0)."""
    return np.array(
        [
            [-width / 2 - r[0], 0.0, 0.0],
            [width / 2 + r[1], 0.0, 0.0],
            [width / 2 + r[2], 0.0, 0.0],
            [width / 2 + r[3], 0.0, 0.0],
        ]
    )


def contact_normals() -> np.ndarray:
    """(4, 3) the object's face normals the fingertips press along: +x thumb, -x the others."""
    return np.array([[1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0]])


def to_object(rot: np.ndarray, pos: np.ndarray, points: np.ndarray) -> np.ndarray:
    return np.asarray(points) @ np.asarray(rot).T + np.asarray(pos)


def tip_centres(model: HandModel, poses: dict[str, np.ndarray]) -> np.ndarray:
    """(4, 3) fingertip sphere centres in the root frame: tip link pose ∘ TipSpec.centre."""
    rows = []
    for role in FINGER_ROLES:
        tip = model.tip(role)
        rows.append((poses[tip.link] @ np.array([*tip.centre, 1.0]))[:3])
    return np.array(rows)


def tip_angles(
    model: HandModel, poses: dict[str, np.ndarray], tip_frame: np.ndarray, wrist_rot: np.ndarray
) -> np.ndarray:
    """(4, 2) Θ_F-11, Θ_F-12: the contact normal n (O's +x for the thumb, -x for the others)
    in each fingertip's (pad normal, side, tip axis) frame ``tip_frame`` (4, 3, 3, columns, in
    the tip link): Θ11 = atan2(n·axis, n·pad), Θ12 = asin(n·side)."""
    out = np.zeros((4, 2))
    for f, role in enumerate(FINGER_ROLES):
        link_in_o = wrist_rot @ poses[model.tip(role).link][:3, :3]
        n = tip_frame[f].T @ (link_in_o.T @ contact_normals()[f])
        out[f] = np.arctan2(n[2], n[0]), np.arcsin(np.clip(n[1], -1.0, 1.0))
    return out


def obstacle_boxes(model: HandModel, fk: UrdfKinematics) -> list[UrdfBox]:
    """The URDF's collision boxes, plus the model's boxes on links whose URDF collision is a
    mesh (the mapping declares those; docs/hands.md)."""
    boxes = fk.boxes()
    with_boxes = {b.link for b in boxes}
    for b in model.boxes:
        if b.link not in with_boxes:
            origin = np.eye(4)
            origin[:3, :3] = Rotation.from_euler("xyz", b.rpy).as_matrix()
            origin[:3, 3] = b.xyz
            boxes.append(UrdfBox(b.link, np.asarray(b.size, dtype=float), origin))
    return boxes


def _box_in_object(
    box: UrdfBox, poses: dict[str, np.ndarray], wrist_rot: np.ndarray, wrist_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and half edges as columns (3, 3) of a box in O."""
    pose = poses[box.link] @ box.origin
    centre = wrist_rot @ pose[:3, 3] + wrist_pos
    return centre, wrist_rot @ pose[:3, :3] * (box.size / 2)


def lowest_box_point(
    boxes: list[UrdfBox],
    poses: dict[str, np.ndarray],
    wrist_rot: np.ndarray,
    wrist_pos: np.ndarray,
    half_width: float,
) -> float:
    """The lowest z in O of any box inside the column |x| <= w/2 (inf if none reaches it):
    per box a linear programme in the box's own coordinates u in [-1, 1]^3."""
    lowest = np.inf
    for box in boxes:
        centre, axes = _box_in_object(box, poses, wrist_rot, wrist_pos)
        res = linprog(
            axes[2],
            A_ub=np.array([axes[0], -axes[0]]),
            b_ub=np.array([half_width - centre[0], half_width + centre[0]]),
            bounds=[(-1, 1)] * 3,
        )
        if res.status == 0:
            lowest = min(lowest, centre[2] + res.fun)
    return float(lowest)


def box_lattice(
    boxes: list[UrdfBox],
    poses: dict[str, np.ndarray],
    wrist_rot: np.ndarray,
    wrist_pos: np.ndarray,
    n: int = 9,
) -> np.ndarray:
    """A lattice of n³ points in every box (faces included), in O: (boxes · n³, 3)."""
    u = np.linspace(-1.0, 1.0, n)
    grid = np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    out = []
    for box in boxes:
        centre, axes = _box_in_object(box, poses, wrist_rot, wrist_pos)
        out.append(centre + grid @ axes.T)
    return np.concatenate(out) if out else np.zeros((0, 3))


def flexion_signs(
    fk: UrdfKinematics, poses: dict[str, np.ndarray], joints: Sequence[str]
) -> np.ndarray:
    """±1 per joint: whether its axis (in the root frame, from the URDF) points along the first
    joint's or against it. The joints must be parallel (asserted)."""
    axes = [poses[fk.child(j)][:3, :3] @ fk.axis(j) for j in joints]
    cos = np.array([a @ axes[0] for a in axes])
    np.testing.assert_allclose(np.abs(cos), 1.0, atol=1e-9, err_msg=f"{joints} not parallel")
    return np.sign(cos)
