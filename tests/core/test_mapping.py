"""The hand mapping format, the URDF + mapping importer and the shipped hands."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.core.hand.mapping import (
    HandImportError,
    hand_from_files,
    import_shipped,
    main,
    mapping_from_hand,
    mapping_json_schema,
    mapping_schema_text,
    parse_mapping,
)
from service.core.hand.model import HandModel, available_hands, load_hand, shipped_file
from service.core.hand.urdf import urdf_from_hand

HANDS = ("allegro_left", "allegro_right", "leap_right")
HANDS_DIR = Path(__file__).resolve().parents[2] / "service" / "hands"
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "hands"


def _files(name: str) -> tuple[str, dict[str, Any]]:
    mapping = json.loads(shipped_file(name, "mapping.json"))
    return shipped_file(name, mapping["urdf"]), mapping


def _import(urdf: str, mapping: dict[str, Any]) -> HandModel:
    return hand_from_files(urdf, json.dumps(mapping))


# --- an independent forward kinematics over the URDF text (not the project's) ---------------


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    def rx(a: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])

    def ry(a: float) -> np.ndarray:
        return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])

    def rz(a: float) -> np.ndarray:
        return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])

    return rz(y) @ ry(p) @ rx(r)


def _axis_angle(axis: np.ndarray, q: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(q) * kx + (1 - math.cos(q)) * kx @ kx


def _numbers(text: str | None, default: str = "0 0 0") -> np.ndarray:
    return np.array([float(v) for v in (text or default).split()])


def urdf_fk(urdf: str, link: str, q: dict[str, float]) -> np.ndarray:
    """The 4x4 pose of ``link`` in the URDF root's frame at joint angles ``q``."""
    robot = ET.fromstring(urdf)
    by_child = {j.find("child").get("link"): j for j in robot.findall("joint")}  # type: ignore[union-attr]
    pose = np.eye(4)
    while link in by_child:
        j = by_child[link]
        origin, axis = j.find("origin"), j.find("axis")
        step = np.eye(4)
        step[:3, :3] = _rpy(*_numbers(None if origin is None else origin.get("rpy")))
        step[:3, 3] = _numbers(None if origin is None else origin.get("xyz"))
        turn = np.eye(4)
        if j.get("type") == "revolute":
            a = _numbers(None if axis is None else axis.get("xyz"), "1 0 0")
            turn[:3, :3] = _axis_angle(a, q.get(str(j.get("name")), 0.0))
        pose = step @ turn @ pose
        link = str(j.find("parent").get("link"))  # type: ignore[union-attr]
    return pose


def _tip_centres(model: HandModel, urdf: str, q: dict[str, float]) -> np.ndarray:
    rows = []
    for f in model.grasping_fingers:
        tip = model.tip(f.role)
        rows.append((urdf_fk(urdf, tip.link, q) @ np.array([*tip.centre, 1.0]))[:3])
    return np.array(rows)


def _random_q(model: HandModel, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    return {
        n: float(rng.uniform(model.joint(n).lower, model.joint(n).upper))
        for n in model.actuated_joint_names
    }


# --- shipped files ---------------------------------------------------------------------------


def test_the_three_hands_are_shipped() -> None:
    assert set(HANDS) <= set(available_hands())


@pytest.mark.parametrize("name", HANDS)
def test_shipped_model_is_a_fresh_import(name: str) -> None:
    fresh = import_shipped(name)
    assert shipped_file(name, "model.json") == fresh.to_json()
    assert load_hand(name) == fresh


def test_shipped_schema_is_the_generated_one() -> None:
    assert (HANDS_DIR / "mapping.schema.json").read_text() == mapping_schema_text()
    assert main(["--check"]) == 0


@pytest.mark.parametrize("name", HANDS)
def test_shipped_mapping_follows_the_schema(name: str) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(json.loads(shipped_file(name, "mapping.json")), mapping_json_schema())


@pytest.mark.parametrize("name", HANDS)
def test_shipped_urdf_and_licences_are_the_public_files(name: str) -> None:
    if not (SHARED / name).is_dir():
        pytest.skip(f"the public files are not at {SHARED / name}")
    for public in (SHARED / name).iterdir():
        if public.name != "SOURCE.txt":
            assert shipped_file(name, public.name) == public.read_text(), public.name
    assert (SHARED / name / "SOURCE.txt").read_text() in shipped_file(name, "SOURCE.txt")


def test_allegro_right_is_its_urdf() -> None:
    """Joints, boxes and tip spheres parsed here from the URDF, independently of the importer."""
    model = load_hand("allegro_right")
    robot = ET.fromstring(shipped_file("allegro_right", "allegro_right.urdf"))
    joints = robot.findall("joint")
    assert [j.name for j in model.joints] == [j.get("name") for j in joints]
    for spec, j in zip(model.joints, joints, strict=True):
        origin = j.find("origin")
        assert origin is not None
        assert spec.xyz == tuple(_numbers(origin.get("xyz")))
        assert spec.rpy == tuple(_numbers(origin.get("rpy")))
        if spec.type == "revolute":
            limit = j.find("limit")
            assert limit is not None
            assert (spec.lower, spec.upper) == (
                float(limit.get("lower", "nan")),
                float(limit.get("upper", "nan")),
            )
            assert spec.axis == tuple(_numbers(j.find("axis").get("xyz")))  # type: ignore[union-attr]
    boxes = [
        (link.get("name"), tuple(_numbers(c.find("geometry/box").get("size"))))  # type: ignore[union-attr]
        for link in robot.findall("link")
        for c in link.findall("collision")
        if c.find("geometry/box") is not None
    ]
    assert [(b.link, b.size) for b in model.boxes] == boxes
    assert len(model.boxes) == 17  # palm + 4 links x 4 fingers
    assert model.actuated_joint_names == [f"joint_{k}.0" for k in range(16)]
    assert model.reference_joint == "joint_12.0" and model.root_link == "palm_link"
    for f in model.grasping_fingers:
        assert f.tip is not None and f.tip.radius == 0.012 and f.tip.centre == (0.0, 0.0, 0.0)
        assert f.tip.link == f"link_{f.joints[-1].removeprefix('joint_')}_tip"
    assert model.finger("middle").joints == ("joint_4.0", "joint_5.0", "joint_6.0", "joint_7.0")
    assert model.tip_ranges == ((-math.pi / 6, math.pi / 2), (-math.pi / 4, math.pi / 4))
    assert model.palm_normal == (1.0, 0.0, 0.0) and model.finger_direction == (0.0, 0.0, 1.0)
    assert model.source["license"].startswith("BSD-2-Clause")


@pytest.mark.parametrize("name", HANDS)
def test_palm_directions_agree_with_the_urdf(name: str) -> None:
    """Flexing the index, middle and ring fingers moves their tips along the palm normal;
    at rest the tips lie along the finger direction from the palm."""
    model = load_hand(name)
    urdf, _ = _files(name)
    normal, direction = np.array(model.palm_normal), np.array(model.finger_direction)
    rest = model.rest_positions()
    bent = dict(rest)
    for role in ("index", "middle", "ring"):
        f = model.finger(role)
        bent.update(
            {
                n: rest[n] + 0.05
                for n, fn in zip(f.joints, f.functions, strict=True)
                if fn == "flexion"
            }
        )
    moved = _tip_centres(model, urdf, bent) - _tip_centres(model, urdf, rest)
    for step in moved[1:]:
        assert step @ normal / np.linalg.norm(step) > 0.9
    palm = urdf_fk(urdf, model.root_link, {})[:3, 3]
    for tip in _tip_centres(model, urdf, rest)[1:]:
        assert (tip - palm) @ direction / np.linalg.norm(tip - palm) > 0.8
    assert abs(normal @ direction) < 1e-9


def test_leap_right_mapping() -> None:
    model = load_hand("leap_right")
    assert model.root_link == "base" and model.reference_joint == "12"
    assert model.finger("index").joints == ("1", "0", "2", "3")
    assert model.finger("index").functions == ("flexion", "abduction", "flexion", "flexion")
    assert model.finger("thumb").joints == ("12", "13", "14", "15")
    # base_joint turns palm_lower by -π/2 about y: the palm's -z is the base's +x
    np.testing.assert_allclose(model.palm_normal, (1, 0, 0), atol=1e-5)
    np.testing.assert_allclose(model.finger_direction, (0, 0, 1), atol=1e-5)
    urdf, _ = _files("leap_right")
    heads = {"thumb": "thumb_tip_head", "index": "index_tip_head"}
    heads |= {"middle": "middle_tip_head", "ring": "ring_tip_head"}
    q = _random_q(model, 3)
    for role, head in heads.items():
        tip = model.tip(role)
        assert tip.radius == 0.01
        centre = urdf_fk(urdf, tip.link, q) @ np.array([*tip.centre, 1.0])
        surface = urdf_fk(urdf, head, q)[:, 3]
        assert np.linalg.norm(centre - surface) == pytest.approx(0.01, abs=1e-9)


def test_allegro_left_mirrors_the_right() -> None:
    left, right = load_hand("allegro_left"), load_hand("allegro_right")
    assert sorted(left.actuated_joint_names) == sorted(right.actuated_joint_names)
    urdf_l, _ = _files("allegro_left")
    urdf_r, _ = _files("allegro_right")
    q = _random_q(right, 5)
    # the left URDF mirrors the geometry and the thumb's axes, but not the spread joints' axes
    spread = [
        n
        for f in right.fingers[1:]
        for n, fn in zip(f.joints, f.functions, strict=True)
        if fn == "abduction"
    ]
    q_left = {n: -v if n in spread else v for n, v in q.items()}
    mirror = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(
        _tip_centres(left, urdf_l, q_left), _tip_centres(right, urdf_r, q) @ mirror, atol=1e-6
    )
    assert left.palm_normal == right.palm_normal
    assert left.finger_direction == right.finger_direction


@pytest.mark.parametrize("name", HANDS)
def test_urdf_export_reimports_to_the_same_model(name: str) -> None:
    model = load_hand(name)
    again = hand_from_files(urdf_from_hand(model), mapping_from_hand(model))
    np.testing.assert_allclose(again.palm_normal, model.palm_normal, atol=1e-15)
    np.testing.assert_allclose(again.finger_direction, model.finger_direction, atol=1e-15)
    same = {"palm_normal": model.palm_normal, "finger_direction": model.finger_direction}
    assert HandModel(**{**again.__dict__, **same}) == model


# --- hands that are not shipped --------------------------------------------------------------


def _transform_urdf(urdf: str, edit: Callable[[str, np.ndarray], np.ndarray], prefix: str) -> str:
    robot = ET.fromstring(urdf)
    for element in robot.iter():
        for key in ("name", "link"):
            if element.tag in ("link", "joint", "parent", "child") and element.get(key):
                element.set(key, prefix + str(element.get(key)))
        for key in ("xyz", "rpy", "size", "radius"):
            if element.get(key) is not None and element.tag != "color":
                kind = f"{element.tag}.{key}"
                values = edit(kind, _numbers(element.get(key)))
                element.set(key, " ".join(repr(float(v)) for v in values))
    return ET.tostring(robot, encoding="unicode")


def _prefix_mapping(mapping: dict[str, Any], prefix: str) -> dict[str, Any]:
    m = json.loads(json.dumps(mapping))
    m["name"] = "test_" + m["name"]
    for key in ("root_link", "reference_joint"):
        m[key] = prefix + m[key]
    if "link" in m["palm"]:
        m["palm"]["link"] = prefix + m["palm"]["link"]
    for f in m["fingers"]:
        for j in f["joints"]:
            j["name"] = prefix + j["name"]
        f["fingertip"]["link"] = prefix + f["fingertip"]["link"]
    return m


@pytest.mark.parametrize("name", HANDS)
def test_a_rescaled_renamed_hand_imports(name: str) -> None:
    scale = 1.2
    urdf, mapping = _files(name)

    def grow(kind: str, v: np.ndarray) -> np.ndarray:
        return v * scale if kind.endswith(("xyz", "size", "radius")) else v

    big_urdf = _transform_urdf(urdf, grow, "big_")
    big_mapping = _prefix_mapping(mapping, "big_")
    for f in big_mapping["fingers"]:
        if "centre" in f["fingertip"]:
            f["fingertip"]["centre"] = [c * scale for c in f["fingertip"]["centre"]]
            f["fingertip"]["radius"] *= scale
    big = _import(big_urdf, big_mapping)
    model = load_hand(name)
    assert big.name == "test_" + name
    assert big.actuated_joint_names == ["big_" + n for n in model.actuated_joint_names]
    for a, b in zip(big.fingers, model.fingers, strict=True):
        assert a.tip is not None and b.tip is not None
        assert a.tip.radius == pytest.approx(b.tip.radius * scale)
    q = _random_q(model, 7)
    np.testing.assert_allclose(
        _tip_centres(big, big_urdf, {"big_" + n: v for n, v in q.items()}),
        _tip_centres(model, urdf, q) * scale,
        atol=1e-9,
    )
    np.testing.assert_allclose(big.palm_normal, model.palm_normal, atol=1e-9)


@pytest.mark.parametrize("name", ["allegro_right", "leap_right"])
def test_a_mirrored_hand_imports(name: str) -> None:
    urdf, mapping = _files(name)

    def mirror(kind: str, v: np.ndarray) -> np.ndarray:
        if kind.endswith("xyz") and kind != "axis.xyz":
            return v * [1, -1, 1]
        if kind == "axis.xyz":  # an axial vector: -M a
            return v * [-1, 1, -1]
        if kind.endswith("rpy"):  # M R M for R = Rz(y) Ry(p) Rx(r)
            return v * [-1, 1, -1]
        return v

    mirrored_urdf = _transform_urdf(urdf, mirror, "m_")
    m = _prefix_mapping(mapping, "m_")
    m["palm"]["normal"] = [a * b for a, b in zip(m["palm"]["normal"], [1, -1, 1], strict=True)]
    m["palm"]["finger_direction"] = [
        a * b for a, b in zip(m["palm"]["finger_direction"], [1, -1, 1], strict=True)
    ]
    for f in m["fingers"]:
        if "centre" in f["fingertip"]:
            f["fingertip"]["centre"][1] *= -1
    mirrored = _import(mirrored_urdf, m)
    model = load_hand(name)
    q = _random_q(model, 11)
    np.testing.assert_allclose(
        _tip_centres(mirrored, mirrored_urdf, {"m_" + n: v for n, v in q.items()}),
        _tip_centres(model, urdf, q) * [1, -1, 1],
        atol=1e-9,
    )
    np.testing.assert_allclose(
        mirrored.palm_normal, np.array(model.palm_normal) * [1, -1, 1], atol=1e-12
    )


# --- errors ----------------------------------------------------------------------------------


def _replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def _edit(mapping: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """Set (or with value ``...`` delete) the element at a dotted path like fingers.1.name."""
    m = json.loads(json.dumps(mapping))
    *head, last = path.split(".")
    node: Any = m
    for part in head:
        node = node[int(part)] if isinstance(node, list) else node[part]
    key: Any = int(last) if isinstance(node, list) else last
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return m


def _error(hand: str, *, urdf: Callable[[str], str] | None = None, **edits: Any) -> str:
    text, mapping = _files(hand)
    for path, value in edits.items():
        mapping = _edit(mapping, path.replace("__", "."), value)
    with pytest.raises(HandImportError) as info:
        hand_from_files(urdf(text) if urdf else text, json.dumps(mapping))
    return str(info.value)


def test_error_joint_not_in_the_urdf() -> None:
    message = _error("allegro_right", fingers__2__joints__0__name="joint_44")
    assert message == "mapping.json: fingers[2].joints[0]: joint 'joint_44' is not in hand.urdf"


def test_error_revolute_joint_without_limit() -> None:
    def drop(urdf: str) -> str:
        robot = ET.fromstring(urdf)
        joint = next(j for j in robot.findall("joint") if j.get("name") == "3")
        joint.remove(joint.find("limit"))  # type: ignore[arg-type]
        return ET.tostring(robot, encoding="unicode")

    assert _error("leap_right", urdf=drop) == "hand.urdf: joint '3': revolute joint without <limit>"


def test_error_mesh_only_fingertip_without_a_sphere() -> None:
    def mesh_tip(urdf: str) -> str:
        start = urdf.index('<link name="link_3.0_tip">')
        return urdf[:start] + _replace(
            urdf[start:], '<sphere radius="0.012"/>', '<mesh filename="tip.stl"/>'
        )

    message = _error("allegro_right", urdf=mesh_tip)
    assert message == (
        "mapping.json: fingers[1].fingertip: link 'link_3.0_tip' has only mesh collisions; "
        'declare "centre" and "radius"'
    )
    leap = _error(
        "leap_right", fingers__1__fingertip__centre=..., fingers__1__fingertip__radius=...
    )
    assert leap.startswith("mapping.json: fingers[1].fingertip: neither link 'fingertip' nor")
    assert leap.endswith('declare "centre" and "radius"')


def test_error_chain_that_is_not_a_chain() -> None:
    message = _error("leap_right", fingers__1__joints__0__name="0", fingers__1__joints__1__name="1")
    assert message == "mapping.json: fingers[1].joints: '1' does not follow '0' in the chain"
    other = _error("allegro_right", fingers__1__joints__3__name="joint_7.0")
    assert (
        other
        == "mapping.json: fingers[1].joints: 'joint_7.0' does not follow 'joint_2.0' in the chain"
    )


def test_error_reference_joint_not_the_thumbs_first() -> None:
    message = _error("leap_right", reference_joint="13")
    assert message == "mapping.json: reference_joint: '13' must be the thumb's first joint"


def test_error_mesh_only_link() -> None:
    def mesh_link(urdf: str) -> str:
        start = urdf.index('<link name="link_2.0">')
        return urdf[:start] + _replace(
            urdf[start:], '<box size="0.0196 0.0275 0.0384"/>', '<mesh filename="l2.stl"/>'
        )

    assert _error("allegro_right", urdf=mesh_link) == (
        "hand.urdf: link 'link_2.0' has only mesh collisions; "
        "declare collision_boxes for it in mapping.json"
    )
    urdf, mapping = _files("allegro_right")
    box = {"link": "link_2.0", "size": [0.0196, 0.0275, 0.0384], "xyz": [0, 0, 0.0192]}
    model = _import(mesh_link(urdf), {**mapping, "collision_boxes": [box]})
    assert model.boxes[-1].link == "link_2.0" and model.boxes[-1].size == (0.0196, 0.0275, 0.0384)


@pytest.mark.parametrize("jtype", ["continuous", "prismatic", "floating"])
def test_error_unsupported_joint_type(jtype: str) -> None:
    def change(urdf: str) -> str:
        return _replace(
            urdf,
            '<joint name="joint_5.0" type="revolute">',
            f'<joint name="joint_5.0" type="{jtype}">',
        )

    assert _error("allegro_right", urdf=change).startswith(
        f"hand.urdf: joint 'joint_5.0': type '{jtype}' is not supported"
    )


def test_error_urdf_tree() -> None:
    def two_roots(urdf: str) -> str:
        return _replace(urdf, "</robot>", '<link name="stray"/></robot>')

    assert _error("allegro_right", urdf=two_roots) == (
        "hand.urdf: the URDF must have one root link, found ['palm_link', 'stray']"
    )

    def loop(urdf: str) -> str:
        extra = '<link name="a"/><link name="b"/>'
        extra += '<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
        extra += '<joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint>'
        return _replace(urdf, "</robot>", extra + "</robot>")

    assert _error("allegro_right", urdf=loop).startswith("hand.urdf: joint 'ab': not connected")
    assert _error("allegro_right", urdf=lambda u: u[:-20]).startswith(
        "hand.urdf: not well-formed XML"
    )

    def unknown_parent(urdf: str) -> str:
        return _replace(urdf, '<parent link="link_1.0"/>', '<parent link="link_1"/>')

    assert _error("allegro_right", urdf=unknown_parent) == (
        "hand.urdf: joint 'joint_2.0': parent link 'link_1' is not declared"
    )


@pytest.mark.parametrize(
    ("edits", "expected"),
    [
        ({"fingers__0__fingertips": {}}, "fingers[0].fingertips: Extra inputs are not permitted"),
        (
            {"fingers__0__joints__1__function": "bend"},
            "fingers[0].joints[1].function: Input should be",
        ),
        ({"format": "grasp-hand-mapping/2"}, "format: Input should be 'grasp-hand-mapping/1'"),
        ({"name": "Leap Right"}, "name: String should match pattern"),
        ({"palm__normal": [0, 0]}, "palm.normal[2]: Field required"),
        (
            {"fingers__1__role": "thumb"},
            "fingers: role 'thumb' must be given to exactly one finger, found fingers[0] and "
            "fingers[1]",
        ),
        (
            {"fingers__1__fingertip": ...},
            "fingers[1]: a finger with role 'index' needs a fingertip",
        ),
        ({"fingers__1__fingertip__radius": ...}, 'declare "centre" and "radius" together'),
        ({"fingertip_ranges": {"theta_11": [1, 0]}}, "fingertip_ranges: theta_11 [1.0, 0.0] must"),
        (
            {"fingers__1__joints__0__rest": "0"},
            "fingers[1].joints[0].rest: Input should be a valid",
        ),
    ],
)
def test_error_invalid_mapping(edits: dict[str, Any], expected: str) -> None:
    message = _error("leap_right", **edits)
    assert message.startswith("mapping.json: ") and expected in message, message


def test_error_invalid_json_names_the_file() -> None:
    urdf, _ = _files("allegro_right")
    with pytest.raises(HandImportError, match=r"^my_hand.json: Invalid JSON"):
        hand_from_files(urdf, "{", mapping_file="my_hand.json")
    with pytest.raises(HandImportError, match=r"(?m)^x.json: fingers: Field required$"):
        parse_mapping('{"format": "grasp-hand-mapping/1"}', "x.json")


@pytest.mark.parametrize(
    ("edits", "expected"),
    [
        ({"root_link": "palm"}, "root_link: link 'palm' is not in hand.urdf"),
        (
            {"palm__link": "thumb_pip"},
            "palm.link: link 'thumb_pip' must be fixed to root_link 'base'",
        ),
        ({"palm__normal": [1, 0, -1]}, "palm: normal and finger_direction are not orthogonal"),
        ({"palm__normal": [0, 0, 0]}, "palm.normal: the vector is zero"),
        (
            {"fingers__2__joints__1__name": "0"},
            "fingers[2].joints[1]: joint '0' is already in fingers[1]",
        ),
        (
            {"fingers__1__joints__0__name": "base_joint"},
            "joint 'base_joint' is fixed, not revolute",
        ),
        (
            {"fingers__1__joints__0__rest": 3.0},
            "fingers[1].joints[0].rest: 3.0 is outside the limits",
        ),
        (
            {"fingers__1__fingertip__link": "dip"},
            "fingers[1].fingertip.link: link 'dip' is not carried",
        ),
        ({"fingers__1__fingertip__link": "tip"}, "fingers[1].fingertip.link: link 'tip' is not in"),
        ({"reference_joint": "99"}, "reference_joint: joint '99' is not in hand.urdf"),
        ({"fingers__1__fingertip__pad": [0, 0, 0]}, "fingers[1].fingertip.pad: the vector is zero"),
        (
            {"collision_boxes": [{"link": "x", "size": [1, 1, 1]}]},
            "collision_boxes[0].link: link 'x'",
        ),
    ],
)
def test_error_mapping_against_the_urdf(edits: dict[str, Any], expected: str) -> None:
    message = _error("leap_right", **edits)
    assert message.startswith("mapping.json: ") and expected in message, message


def test_a_rest_finger_and_an_explicit_rest() -> None:
    """An extra finger held at rest imports, and the root may be a link below the URDF's root."""
    urdf, mapping = _files("leap_right")
    m = json.loads(json.dumps(mapping))
    ring = m["fingers"][3]
    m["fingers"].append({"name": "little", "role": "rest", "joints": ring["joints"]})
    m["fingers"][3] = {**ring, "joints": [{"name": "9", "function": "flexion", "rest": 0.2}]}
    m["fingers"][3]["fingertip"] = {"link": "mcp_joint_3", "centre": [0, 0, 0], "radius": 0.01}
    with pytest.raises(HandImportError, match=r"fingers\[4\].joints\[0\]: joint '9' is already"):
        _import(urdf, m)
    m["fingers"][4]["joints"] = ring["joints"][1:]
    model = _import(urdf, m)
    assert model.finger("rest").tip is None and model.finger("ring").rest == (0.2,)
    assert model.rest_positions()["9"] == 0.2
    m["root_link"] = m["palm"]["link"] = "palm_lower"
    inner = _import(urdf, m)
    assert inner.root_link == "palm_lower" and "base_joint" not in [j.name for j in inner.joints]
    assert inner.palm_normal == (0.0, 0.0, -1.0)
