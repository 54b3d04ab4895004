"""URDF import and export of hand models.

Only what the solver uses is read: joints (origins, axes, limits) and collision primitives
(boxes for the palm and links, the fingertip spheres' radius). The finger roles and the
fingertip virtual-joint ranges are not URDF concepts, so the importer takes them as arguments;
their defaults are the Allegro Hand's.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping

from service.core.hand_model import FINGER_ROLES, BoxSpec, FingerSpec, HandModel, JointSpec

# Allegro Hand: index 0-3, middle 4-7, ring 8-11, thumb 12-15 (DESIGN.md).
ALLEGRO_FINGERS: Mapping[str, tuple[str, str, str, str]] = {
    "thumb": ("joint_12.0", "joint_13.0", "joint_14.0", "joint_15.0"),
    "index": ("joint_0.0", "joint_1.0", "joint_2.0", "joint_3.0"),
    "middle": ("joint_4.0", "joint_5.0", "joint_6.0", "joint_7.0"),
    "ring": ("joint_8.0", "joint_9.0", "joint_10.0", "joint_11.0"),
}
# Θ_F-11 from -30° (contact behind the pad normal) to 90° (the very tip), centred on a contact
# 30° towards the tip; Θ_F-12 ±45° sideways. The fingertip sphere is usable over that cap
# without the distal link's box touching the object.
DEFAULT_TIP_RANGES = ((-math.pi / 6, math.pi / 2), (-math.pi / 4, math.pi / 4))


def _floats(text: str | None, default: str = "0 0 0") -> tuple[float, float, float]:
    x, y, z = (float(v) for v in (text or default).split())
    return (x, y, z)


def hand_from_urdf(
    text: str,
    *,
    name: str = "allegro_right",
    fingers: Mapping[str, tuple[str, str, str, str]] = ALLEGRO_FINGERS,
    reference_joint: str = "joint_12.0",
    tip_ranges: tuple[tuple[float, float], tuple[float, float]] = DEFAULT_TIP_RANGES,
    source: Mapping[str, str] | None = None,
) -> HandModel:
    """Build a :class:`HandModel` from URDF text."""
    robot = ET.fromstring(text)
    joints: list[JointSpec] = []
    for j in robot.findall("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")
        jtype = j.get("type", "")
        if jtype not in ("revolute", "fixed"):
            raise ValueError(f"joint {j.get('name')!r}: type {jtype!r} is not supported")
        joints.append(
            JointSpec(
                name=str(j.get("name")),
                type=jtype,
                parent=str(j.find("parent").get("link")),  # type: ignore[union-attr]
                child=str(j.find("child").get("link")),  # type: ignore[union-attr]
                xyz=_floats(origin.get("xyz") if origin is not None else None),
                rpy=_floats(origin.get("rpy") if origin is not None else None),
                axis=_floats(axis.get("xyz") if axis is not None else None, "1 0 0"),
                lower=float(limit.get("lower", 0.0)) if limit is not None else 0.0,
                upper=float(limit.get("upper", 0.0)) if limit is not None else 0.0,
            )
        )
    children = {j.child for j in joints}
    roots = [link.get("name") for link in robot.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ValueError(f"URDF must have exactly one root link, found {roots}")

    boxes: list[BoxSpec] = []
    sphere_links: dict[str, float] = {}
    for link in robot.findall("link"):
        lname = str(link.get("name"))
        for col in link.findall("collision"):
            origin = col.find("origin")
            geom = col.find("geometry")
            box = geom.find("box") if geom is not None else None
            sphere = geom.find("sphere") if geom is not None else None
            if box is not None:
                boxes.append(
                    BoxSpec(
                        link=lname,
                        size=_floats(box.get("size")),
                        xyz=_floats(origin.get("xyz") if origin is not None else None),
                        rpy=_floats(origin.get("rpy") if origin is not None else None),
                    )
                )
            elif sphere is not None:
                sphere_links[lname] = float(sphere.get("radius", "nan"))

    by_parent: dict[str, list[JointSpec]] = {}
    for spec in joints:
        by_parent.setdefault(spec.parent, []).append(spec)
    specs = []
    for role in FINGER_ROLES:
        last = next(j for j in joints if j.name == fingers[role][-1])
        tip = _sphere_below(last.child, by_parent, sphere_links)
        specs.append(FingerSpec(role=role, joints=fingers[role], tip_link=tip))
    radii = {sphere_links[f.tip_link] for f in specs}
    if len(radii) != 1:
        raise ValueError(f"fingertip spheres must share one radius, found {sorted(radii)}")
    return HandModel(
        name=name,
        root_link=str(roots[0]),
        reference_joint=reference_joint,
        tip_radius=radii.pop(),
        joints=tuple(joints),
        fingers=tuple(specs),
        boxes=tuple(boxes),
        tip_ranges=tip_ranges,
        source=dict(source or {}),
    )


def _sphere_below(
    link: str, by_parent: Mapping[str, list[JointSpec]], sphere_links: Mapping[str, float]
) -> str:
    """The first link at or below ``link``, through fixed joints, with a sphere collision."""
    frontier = [link]
    while frontier:
        current = frontier.pop(0)
        if current in sphere_links:
            return current
        frontier += [j.child for j in by_parent.get(current, []) if j.type == "fixed"]
    raise ValueError(f"no fingertip sphere below link {link!r}")


def _fmt(values: tuple[float, float, float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def urdf_from_hand(model: HandModel) -> str:
    """Write a model as URDF: the kinematic tree and the collision primitives (no meshes)."""
    robot = ET.Element("robot", name=model.name)
    links = [model.root_link] + [j.child for j in model.joints]
    tips = {f.tip_link for f in model.fingers}
    for lname in links:
        link = ET.SubElement(robot, "link", name=lname)
        for b in (b for b in model.boxes if b.link == lname):
            col = ET.SubElement(link, "collision")
            ET.SubElement(col, "origin", xyz=_fmt(b.xyz), rpy=_fmt(b.rpy))
            ET.SubElement(ET.SubElement(col, "geometry"), "box", size=_fmt(b.size))
        if lname in tips:
            col = ET.SubElement(link, "collision")
            ET.SubElement(col, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(ET.SubElement(col, "geometry"), "sphere", radius=repr(model.tip_radius))
    for j in model.joints:
        joint = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        ET.SubElement(joint, "parent", link=j.parent)
        ET.SubElement(joint, "child", link=j.child)
        ET.SubElement(joint, "origin", xyz=_fmt(j.xyz), rpy=_fmt(j.rpy))
        if j.type == "revolute":
            ET.SubElement(joint, "axis", xyz=_fmt(j.axis))
            ET.SubElement(
                joint, "limit", lower=repr(j.lower), upper=repr(j.upper), effort="15", velocity="7"
            )
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
