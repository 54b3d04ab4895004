"""Slow, loop-based references to cross-check the compiled kernels (not used at run time)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from service.core.hand_model import HandModel


def link_poses(model: HandModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Palm-frame 4x4 pose of every link, walking the URDF tree joint by joint."""
    angles = dict(zip(model.actuated_joint_names, q, strict=True))
    poses = {model.root_link: np.eye(4)}
    pending = list(model.joints)
    while pending:
        for j in list(pending):
            if j.parent not in poses:
                continue
            origin = np.eye(4)
            origin[:3, :3] = Rotation.from_euler("xyz", j.rpy).as_matrix()
            origin[:3, 3] = j.xyz
            motion = np.eye(4)
            if j.type == "revolute":
                axis = np.asarray(j.axis) / np.linalg.norm(j.axis)
                motion[:3, :3] = Rotation.from_rotvec(axis * angles[j.name]).as_matrix()
            poses[j.child] = poses[j.parent] @ origin @ motion
            pending.remove(j)
    return poses


def tip_centres_in_object(
    model: HandModel, q: np.ndarray, wrist_rot: np.ndarray, wrist_pos: np.ndarray
) -> np.ndarray:
    """(4, 3) fingertip centres in O for one configuration, order T, I, M, R."""
    poses = link_poses(model, q)
    return np.array([wrist_rot @ poses[f.tip_link][:3, 3] + wrist_pos for f in model.fingers])


def box_points(model: HandModel, q: np.ndarray, n: int = 9) -> list[np.ndarray]:
    """A lattice of n³ points inside every collision box, palm frame."""
    poses = link_poses(model, q)
    u = np.linspace(-1, 1, n)
    grid = np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    out = []
    for b in model.boxes:
        local = grid * (np.asarray(b.size) / 2)
        rot = Rotation.from_euler("xyz", b.rpy).as_matrix()
        in_link = local @ rot.T + np.asarray(b.xyz)
        pose = poses[b.link]
        out.append(in_link @ pose[:3, :3].T + pose[:3, 3])
    return out
