"""A hand placed for a joint vector and a wrist pose: every link's pose, the collision boxes and
the fingertip spheres, by the service's forward kinematics (:mod:`service.core.kinematics.tree`),
so that a viewer draws an answer without doing kinematics of its own."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from service.api.errors import ApiError
from service.api.view_schemas import ForwardKinematicsRequest
from service.core.hand.model import HandModel
from service.core.kinematics.tree import (
    collision_geometry,
    forward_kinematics,
    in_frame,
    kinematics_for,
)


def joint_vector(model: HandModel, names: list[str], positions: list[float]) -> np.ndarray:
    """The angles in ``model.actuated_joint_names`` order; 422 naming ``joints.name`` unless
    ``names`` are exactly the actuated joints, each once."""
    order = model.actuated_joint_names
    index = {name: k for k, name in enumerate(order)}
    repeated = sorted(name for name, count in Counter(names).items() if count > 1)
    unknown = [name for name in names if name not in index]
    missing = [name for name in order if name not in set(names)]
    for problem, listed in (("repeats", repeated), ("has unknown", unknown), ("lacks", missing)):
        if listed:
            raise ApiError(
                422,
                "invalid_value",
                f"joints.name {problem} joint(s) {', '.join(listed)}; hand {model.name!r} has "
                f"the actuated joints {', '.join(order)}",
                "joints.name",
            )
    q = np.empty(len(order))
    q[[index[name] for name in names]] = positions
    return q


def _pose(rot: np.ndarray, pos: np.ndarray) -> dict[str, list[float]]:
    return {"position": pos.tolist(), "orientation": Rotation.from_matrix(rot).as_quat().tolist()}


def place_hand(model: HandModel, body: ForwardKinematicsRequest) -> dict[str, Any]:
    """The answer of ``POST /hands/{name}/forward_kinematics``."""
    q = joint_vector(model, body.joints.name, body.joints.position)
    wrist = body.wrist
    frame = "root"
    wrist_rot = wrist_pos = None
    if wrist is not None:
        if wrist.link is not None and wrist.link != model.root_link:
            raise ApiError(
                422,
                "invalid_value",
                f"wrist.link is {wrist.link!r}, but the pose must be of the hand's root link "
                f"{model.root_link!r}",
                "wrist.link",
            )
        frame = wrist.frame or "given"
        wrist_rot = Rotation.from_quat(wrist.orientation).as_matrix()
        wrist_pos = np.asarray(wrist.position, dtype=float)
    rot, pos = in_frame(*forward_kinematics(model, q), wrist_rot, wrist_pos)
    geometry = collision_geometry(model, q, wrist_rot, wrist_pos)
    box_quats = (
        Rotation.from_matrix(geometry.box_rot).as_quat().tolist() if geometry.box_link else []
    )
    return {
        "hand": model.name,
        "root_link": model.root_link,
        "frame": frame,
        "links": [
            {"name": name, **_pose(rot[k], pos[k])}
            for k, name in enumerate(kinematics_for(model).links)
        ],
        "boxes": [
            {
                "link": link,
                "size": (2.0 * geometry.box_half[k]).tolist(),
                "position": geometry.box_centre[k].tolist(),
                "orientation": box_quats[k],
            }
            for k, link in enumerate(geometry.box_link)
        ],
        "spheres": [
            {
                "finger": finger,
                "link": geometry.sphere_link[k],
                "radius": float(geometry.sphere_radius[k]),
                "position": geometry.sphere_centre[k].tolist(),
            }
            for k, finger in enumerate(geometry.sphere_finger)
        ],
    }
