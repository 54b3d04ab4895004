"""The ``/grasp`` answer: solved configurations as plain JSON-ready dictionaries.

Shared by the HTTP service and ``python -m offline solve`` so both speak one format.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from service.core.hand_model import FINGER_ROLES, HandModel
from service.core.solver import STATUS_TEXT, Configurations


def pose_matrix(position: object, orientation: object) -> np.ndarray:
    """4x4 pose from a position (3,) and a quaternion [x, y, z, w]."""
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(np.asarray(orientation, dtype=float)).as_matrix()
    m[:3, 3] = np.asarray(position, dtype=float)
    return m


def grasp_answers(
    model: HandModel,
    configs: Configurations,
    *,
    method: str,
    table_version: int | None = None,
    regions: list[int | None] | None = None,
    world_from_object: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """One answer dict per configuration; positions in O, or in the world frame if given."""
    rot = configs.wrist_rotation
    pos = configs.wrist_position
    ref = configs.reference_points
    tips = configs.tip_centres
    contacts = configs.contacts
    frame = "object"
    if world_from_object is not None:
        r_wo = world_from_object[:3, :3]
        p_wo = world_from_object[:3, 3]
        rot = np.einsum("ij,njk->nik", r_wo, rot)
        pos = pos @ r_wo.T + p_wo
        ref = ref @ r_wo.T + p_wo
        tips = tips @ r_wo.T + p_wo
        contacts = contacts @ r_wo.T + p_wo
        frame = "world"
    quats = Rotation.from_matrix(rot).as_quat()
    names = model.actuated_joint_names
    status = configs.status
    valid = configs.valid
    answers = []
    for i in range(configs.n):
        q = configs.quality[i]
        wa = configs.wrist_angles[i]
        ta = configs.tip_angles[i]
        answers.append(
            {
                "hand": model.name,
                "table_version": table_version,
                "region": None if regions is None else regions[i],
                "method": method,
                "height": float(configs.heights[i]),
                "width": float(configs.widths[i]),
                "wrist": {
                    "position": pos[i].tolist(),
                    "orientation": quats[i].tolist(),
                    "frame": frame,
                    "link": model.root_link,
                },
                "reference_point": ref[i].tolist(),
                "joints": {"name": names, "position": configs.joints[i].tolist()},
                "virtual_joints": {
                    "wrist": {
                        "theta_h4": float(wa[0]),
                        "theta_h5": float(wa[1]),
                        "theta_h6": float(wa[2]),
                    },
                    "fingertips": {
                        role: {"theta_11": float(ta[f, 0]), "theta_12": float(ta[f, 1])}
                        for f, role in enumerate(FINGER_ROLES)
                    },
                },
                "contacts": {
                    role: {
                        "point": contacts[i, f].tolist(),
                        "fingertip_centre": tips[i, f].tolist(),
                    }
                    for f, role in enumerate(FINGER_ROLES)
                },
                "quality": {
                    "q": float(q[0]),
                    "hand": float(q[1]),
                    "fingertips": float(q[2]),
                    "height": float(q[3]),
                },
                "allowed_height": float(configs.allowed_height[i]),
                "within_limits": bool(configs.within_limits[i]),
                "valid": bool(valid[i]),
                "status": STATUS_TEXT[int(status[i])],
            }
        )
    return answers
