"""Reading and writing the URDF of a hand.

:func:`read_urdf` reads what a hand model needs from a URDF (the joint tree with origins, axes
and limits, and each link's collision primitives) and checks it is one connected tree of
revolute and fixed joints. The finger roles, fingertips and palm come from the mapping file
(:mod:`service.core.hand.mapping`). :func:`urdf_from_hand` writes a model back as URDF: the
kinematic tree, the collision boxes and the fingertip spheres, no meshes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from service.core.hand.model import HandModel, JointSpec, Vec3

SUPPORTED_JOINT_TYPES = ("revolute", "fixed")


class HandImportError(ValueError):
    """A URDF or mapping file that cannot be imported; the message names the file and element."""


@dataclass(frozen=True)
class Collision:
    """One ``<collision>`` of a link: ``kind`` is the geometry's tag (box, sphere, mesh, ...)."""

    kind: str
    xyz: Vec3
    rpy: Vec3
    size: Vec3 | None = None  # box
    radius: float | None = None  # sphere


@dataclass(frozen=True)
class UrdfHand:
    """What :func:`read_urdf` keeps of a URDF: links in file order, joints, collisions, root."""

    name: str
    root: str
    links: tuple[str, ...]
    joints: tuple[JointSpec, ...]
    collisions: dict[str, tuple[Collision, ...]]

    def joint(self, name: str) -> JointSpec | None:
        return next((j for j in self.joints if j.name == name), None)

    def parent_joint(self, link: str) -> JointSpec | None:
        return next((j for j in self.joints if j.child == link), None)

    def child_joints(self, link: str) -> list[JointSpec]:
        return [j for j in self.joints if j.parent == link]

    def subtree(self, link: str) -> list[str]:
        """``link`` and every link below it, in file order."""
        below = {link}
        frontier = [link]
        while frontier:
            for j in self.child_joints(frontier.pop()):
                below.add(j.child)
                frontier.append(j.child)
        return [name for name in self.links if name in below]


def _vector(text: str | None, default: Vec3 | None, where: str) -> Vec3:
    if text is None and default is not None:
        return default
    if text is None:
        raise HandImportError(f"{where}: missing")
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise HandImportError(f"{where}: expected three numbers, got {text!r}")
    return (values[0], values[1], values[2])


def _number(text: str | None, default: float | None, where: str) -> float:
    if text is None and default is not None:
        return default
    if text is None:
        raise HandImportError(f"{where}: missing")
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise HandImportError(f"{where}: expected a number, got {text!r}")
    return value


def _origin(element: ET.Element, where: str) -> tuple[Vec3, Vec3]:
    origin = element.find("origin")
    if origin is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    zero = (0.0, 0.0, 0.0)
    return (
        _vector(origin.get("xyz"), zero, f"{where}: <origin xyz>"),
        _vector(origin.get("rpy"), zero, f"{where}: <origin rpy>"),
    )


def _collision(element: ET.Element, where: str) -> Collision:
    xyz, rpy = _origin(element, where)
    geometry = element.find("geometry")
    shape = None if geometry is None else next(iter(geometry), None)
    if shape is None:
        raise HandImportError(f"{where}: <collision> without a <geometry> shape")
    if shape.tag == "box":
        size = _vector(shape.get("size"), None, f"{where}: <box size>")
        if not all(s > 0 for s in size):
            raise HandImportError(f"{where}: <box size> must be three positive lengths")
        return Collision("box", xyz, rpy, size=size)
    if shape.tag == "sphere":
        radius = _number(shape.get("radius"), None, f"{where}: <sphere radius>")
        if not radius > 0:
            raise HandImportError(f"{where}: <sphere radius> must be positive")
        return Collision("sphere", xyz, rpy, radius=radius)
    return Collision(shape.tag, xyz, rpy)


def read_urdf(text: str, file: str = "hand.urdf") -> UrdfHand:
    """Parse URDF text; raise :class:`HandImportError` naming ``file`` and the element."""
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as exc:
        raise HandImportError(f"{file}: not well-formed XML: {exc}") from None
    if robot.tag != "robot":
        raise HandImportError(f"{file}: the document element is <{robot.tag}>, not <robot>")
    links: list[str] = []
    collisions: dict[str, tuple[Collision, ...]] = {}
    for k, link in enumerate(robot.findall("link")):
        name = link.get("name")
        if not name:
            raise HandImportError(f"{file}: <link> number {k + 1} has no name")
        if name in collisions:
            raise HandImportError(f"{file}: link {name!r} is declared twice")
        links.append(name)
        collisions[name] = tuple(
            _collision(c, f"{file}: link {name!r}: collision {i}")
            for i, c in enumerate(link.findall("collision"))
        )
    joints: list[JointSpec] = []
    parent_of: dict[str, str] = {}
    for k, joint in enumerate(robot.findall("joint")):
        name = joint.get("name")
        if not name:
            raise HandImportError(f"{file}: <joint> number {k + 1} has no name")
        where = f"{file}: joint {name!r}"
        if any(j.name == name for j in joints):
            raise HandImportError(f"{where}: declared twice")
        jtype = joint.get("type", "")
        if jtype not in SUPPORTED_JOINT_TYPES:
            raise HandImportError(
                f"{where}: type {jtype!r} is not supported (only revolute and fixed joints)"
            )
        ends = {}
        for tag in ("parent", "child"):
            element = joint.find(tag)
            link_name = None if element is None else element.get("link")
            if not link_name:
                raise HandImportError(f"{where}: missing <{tag} link=...>")
            if link_name not in collisions:
                raise HandImportError(f"{where}: {tag} link {link_name!r} is not declared")
            ends[tag] = link_name
        if ends["child"] in parent_of:
            raise HandImportError(
                f"{where}: link {ends['child']!r} is already the child of joint "
                f"{parent_of[ends['child']]!r}"
            )
        parent_of[ends["child"]] = name
        xyz, rpy = _origin(joint, where)
        element = joint.find("axis")
        axis = _vector(
            None if element is None else element.get("xyz"), (1.0, 0.0, 0.0), f"{where}: <axis>"
        )  # URDF's default axis is x
        norm = math.sqrt(sum(a * a for a in axis))
        if norm > 1e-9 and abs(norm - 1.0) > 1e-12:
            axis = (axis[0] / norm, axis[1] / norm, axis[2] / norm)
        lower = upper = 0.0
        if jtype == "revolute":
            if norm <= 1e-9:
                raise HandImportError(f"{where}: <axis> is zero")
            limit = joint.find("limit")
            if limit is None:
                raise HandImportError(f"{where}: revolute joint without <limit>")
            lower = _number(limit.get("lower"), 0.0, f"{where}: <limit lower>")
            upper = _number(limit.get("upper"), 0.0, f"{where}: <limit upper>")
            if not lower < upper:
                raise HandImportError(f"{where}: <limit> {lower}..{upper} is empty")
        joints.append(
            JointSpec(
                name=name,
                type=jtype,
                parent=ends["parent"],
                child=ends["child"],
                xyz=xyz,
                rpy=rpy,
                axis=axis,
                lower=lower,
                upper=upper,
            )
        )
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise HandImportError(f"{file}: the URDF must have one root link, found {roots}")
    hand = UrdfHand(
        name=robot.get("name", ""),
        root=roots[0],
        links=tuple(links),
        joints=tuple(joints),
        collisions=collisions,
    )
    connected = set(hand.subtree(hand.root))
    for j in joints:  # a link in a cycle has a parent but is not below the root
        if j.child not in connected:
            raise HandImportError(
                f"{file}: joint {j.name!r}: not connected to the root link {hand.root!r}"
            )
    return hand


def _fmt(values: tuple[float, ...]) -> str:
    return " ".join(repr(float(v)) for v in values)


def urdf_from_hand(model: HandModel) -> str:
    """Write a model as URDF: the kinematic tree, collision boxes and tip spheres (no meshes)."""
    robot = ET.Element("robot", name=model.name)
    # links with boxes in the boxes' order (so a re-import lists the boxes as the model does)
    links = list(dict.fromkeys([model.root_link, *(b.link for b in model.boxes)]))
    links += [j.child for j in model.joints if j.child not in links]
    tips = [f.tip for f in model.fingers if f.tip is not None]
    for lname in links:
        link = ET.SubElement(robot, "link", name=lname)
        for b in (b for b in model.boxes if b.link == lname):
            col = ET.SubElement(link, "collision")
            ET.SubElement(col, "origin", xyz=_fmt(b.xyz), rpy=_fmt(b.rpy))
            ET.SubElement(ET.SubElement(col, "geometry"), "box", size=_fmt(b.size))
        for tip in (t for t in tips if t.link == lname):
            col = ET.SubElement(link, "collision")
            ET.SubElement(col, "origin", xyz=_fmt(tip.centre), rpy="0.0 0.0 0.0")
            ET.SubElement(ET.SubElement(col, "geometry"), "sphere", radius=repr(tip.radius))
    for j in model.joints:
        joint = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        ET.SubElement(joint, "parent", link=j.parent)
        ET.SubElement(joint, "child", link=j.child)
        ET.SubElement(joint, "origin", xyz=_fmt(j.xyz), rpy=_fmt(j.rpy))
        ET.SubElement(joint, "axis", xyz=_fmt(j.axis))
        if j.type == "revolute":
            ET.SubElement(
                joint, "limit", lower=repr(j.lower), upper=repr(j.upper), effort="15", velocity="7"
            )
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
