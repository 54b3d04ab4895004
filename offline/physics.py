"""Does an answer's grasp hold a real box? A MuJoCo check of one grasp or of many.

The protocol (docs/physics.md): the hand of :mod:`offline.mjcf` fixed at the answer's wrist
pose, at its grasp posture, a free box of the queried size at rest in place (continuing
``below`` the grasp plane), gravity off. The position targets ramp from the grasp posture to
the answer's own squeeze posture and settle; then, from that one state, gravity (9.81 m/s²)
along each of ±x, ±y, ±z of the object frame for ``duration``. A direction *holds* when the box
never moved more than ``displacement_limit`` nor turned more than ``rotation_limit_deg`` from
where the answer put it. Static checks at the grasp posture: no collision box of the hand
inside the box deeper than ``penetration_limit``, and no two fingers, or a finger and the palm,
interpenetrating deeper than that (structural pairs excluded, see :class:`StaticPlan`).

Everything is plain data (frozen dataclasses of floats and strings), so :func:`check_grasps`
sends grasps to a process pool as they are; each check builds its own MuJoCo model.
"""

from __future__ import annotations

import io
import math
import os
import pickle
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from offline.extras import require_figures
from offline.mjcf import (
    OBJECT_BODY,
    TIP_SUFFIX,
    SceneSpec,
    box_corners,
    grasp_spec,
    hand_spec,
)
from offline.workers import build_pool, stop
from service.api.wire import to_wire
from service.core.answer import GraspAnswer
from service.core.hand.model import HandModel, joint_order
from service.core.hand.roles import FINGER_ROLES

Vec3 = tuple[float, float, float]
GRAVITY = 9.81  # m/s²
DIRECTIONS: dict[str, Vec3] = {
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0),
    "-z": (0.0, 0.0, -1.0),
}  # gravity directions in O; "+z" pulls the box into the hand, "-z" out of it


@dataclass(frozen=True)
class PhysicsParams:
    """The check's parameters; every build stores them (:meth:`as_dict`).

    ``below``: how far the box continues under the grasp plane, m; ``None`` makes it the box's
    height (its centre on the grasp plane, the contacts at mid-height of its faces) but at
    least ``min_below``: a 1 mm query is then a box whose top is 1 mm above the contacts, not a
    2 mm plate held edge-on by round fingertips (which turns out of the grasp, docs/physics.md).
    ``y_margin``: the box's extent beyond the contacts' y range, each side: the displacement
    limit, so the contacts of any box that holds stay on its faces.
    """

    friction: float = 1.0
    mass: float = 0.1  # kg
    below: float | None = None  # m
    min_below: float = 0.01  # m, where below is None
    y_margin: float = 0.02  # m
    duration: float = 2.0  # s of gravity per direction
    ramp: float = 0.3  # s: targets from the grasp to the squeeze posture (smoothstep)
    settle: float = 0.3  # s at the squeeze targets before gravity
    timestep: float = 0.001  # s
    impratio: float = 10.0  # elliptic cones; frictional constraints 10x harder than normal
    sample_every: float = 0.01  # s: the box's pose is checked this often for the limits
    displacement_limit: float = 0.02  # m
    rotation_limit_deg: float = 15.0
    penetration_limit: float = 0.001  # m

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PhysicsParams:
        return cls(**dict(data))

    def below_for(self, height: float) -> float:
        if self.below is None:
            return max(float(height), self.min_below)
        return float(self.below)


@dataclass(frozen=True)
class GraspInputs:
    """One grasp as the check needs it, all in O: the wrist pose (root link; quaternion
    [x, y, z, w]), the grasp and squeeze postures (over ``joint_names``), the four contact
    points (thumb, index, middle, ring) and the joint stiffness the squeeze was made for."""

    height: float
    width: float
    wrist_pos: Vec3
    wrist_quat: tuple[float, float, float, float]
    joint_names: tuple[str, ...]
    grasp: tuple[float, ...]
    squeeze: tuple[float, ...]
    contacts: tuple[Vec3, ...]  # per finger of ``roles``
    stiffness: float
    region: int | None = None
    roles: tuple[str, ...] = FINGER_ROLES  # the grasp type's fingers (the answer's roles)

    @classmethod
    def from_answer(
        cls,
        answer: GraspAnswer | Mapping[str, Any],
        *,
        squeeze: Sequence[float] | None = None,
        stiffness: float | None = None,
        region: int | None = None,
    ) -> GraspInputs:
        """From an answer in the object frame (the core's, or its JSON); ``squeeze`` and
        ``stiffness`` default to the answer's own (``postures.squeeze``,
        ``execution.stiffness``), ``region`` to the answer's."""
        wire: Mapping[str, Any] = to_wire(answer) if isinstance(answer, GraspAnswer) else answer
        if wire["wrist"]["frame"] != "object":
            raise ValueError("the physics check needs an answer in the object frame")
        if squeeze is None:
            squeeze = wire["postures"]["squeeze"]["position"]
        if stiffness is None:
            stiffness = wire["execution"]["stiffness"]
        names = tuple(wire["joints"]["name"])
        roles = tuple(wire.get("roles", FINGER_ROLES))
        grasp = tuple(float(v) for v in wire["joints"]["position"])
        if len(squeeze) != len(names):
            raise ValueError(f"squeeze has {len(squeeze)} joints, the answer {len(names)}")
        return cls(
            height=float(wire["height"]),
            width=float(wire["width"]),
            wrist_pos=_vec3(wire["wrist"]["position"]),
            wrist_quat=_quat(wire["wrist"]["orientation"]),
            joint_names=names,
            grasp=grasp,
            squeeze=tuple(float(v) for v in squeeze),
            contacts=tuple(_vec3(wire["contacts"][r]["point"]) for r in roles),
            stiffness=float(stiffness),
            region=wire.get("region") if region is None else int(region),
            roles=roles,
        )

    def scene(self, params: PhysicsParams) -> SceneSpec:
        lo, hi = box_corners(
            self.height, self.width, self.contacts, params.below_for(self.height),
            params.y_margin,
        )  # fmt: skip
        return SceneSpec(
            wrist_pos=self.wrist_pos, wrist_quat=self.wrist_quat, box_lo=lo, box_hi=hi,
            box_mass=params.mass, friction=params.friction, stiffness=self.stiffness,
            timestep=params.timestep, impratio=params.impratio,
        )  # fmt: skip


def _vec3(v: Sequence[float]) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _quat(v: Sequence[float]) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


@dataclass(frozen=True)
class DirectionResult:
    """One gravity direction: the box's largest displacement (m) and rotation (deg) from where
    the answer put it, up to the end or until it was decided (a limit exceeded)."""

    held: bool
    displacement: float
    rotation_deg: float
    unstable: bool = False  # MuJoCo reset the state (bad accelerations): not a verdict


@dataclass(frozen=True)
class Penetration:
    """Two geoms (hand geom names ``link/boxK`` or ``role/tip``, or ``object``) overlapping
    ``depth`` m at the grasp posture."""

    geom1: str
    geom2: str
    depth: float


@dataclass(frozen=True)
class GraspPhysics:
    """The check of one grasp: ``held`` in all six directions, ``static_ok`` (no penetration
    beyond the limit), per-direction results, the deepest penetration found (m), and a short
    ``reason`` when it is not ``ok``."""

    height: float
    width: float
    region: int | None
    held: bool
    static_ok: bool
    directions: dict[str, DirectionResult]
    penetration: float
    penetrations: tuple[Penetration, ...]
    squeeze_shift: float  # m the squeeze moved the box before gravity
    squeeze_turn_deg: float
    tips_in_contact: tuple[str, ...]  # after the squeeze
    tip_gap: float  # m: largest |distance| of a fingertip sphere to the box at the grasp
    squeezed_penetration: float  # m: the deepest of the same pairs after the squeeze (a note)
    reason: str | None
    seconds: float = field(compare=False)

    @property
    def ok(self) -> bool:
        return self.held and self.static_ok

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def store_row(self) -> dict[str, Any]:
        """The keys ``service.store.physics`` keeps (without the grid indices ``i``, ``j``)."""
        return {
            "height": self.height,
            "width": self.width,
            "region": self.region,
            "held": self.held,
            "static_ok": self.static_ok,
            "directions": {k: asdict(v) for k, v in self.directions.items()},
            "penetration": self.penetration,
            "reason": self.reason,
        }


# --------------------------------------------------------------------------- static checks
@dataclass(frozen=True)
class StaticPlan:
    """Which geom pairs the static check looks at, per hand (independent of the grasp).

    ``object_geoms``: every collision box of the hand (the fingertip spheres are meant to touch
    the box). ``self_pairs``: pairs of hand geoms on two different fingers, or on a finger and
    the palm (links above every finger joint), except the *structural* ones: pairs on
    neighbouring bodies (parent and child, through fixed joints: they meet at their joint by
    construction) and pairs already interpenetrating beyond the limit at the all-rest posture
    (``excluded`` lists those; the coarse boxes overlap there on the real hand's design, so it
    is no property of a grasp).
    """

    object_geoms: tuple[str, ...]
    tip_geoms: tuple[str, ...]
    self_pairs: tuple[tuple[str, str], ...]
    excluded: tuple[tuple[str, str], ...]


def _link_owners(model: HandModel) -> dict[str, str]:
    """Each link's finger name, or ``"palm"`` above every finger joint."""
    finger_of = {j: f.name for f in model.fingers for j in f.joints}
    owner = {model.root_link: "palm"}
    for joint in joint_order(model):
        owner[joint.child] = finger_of.get(joint.name, owner[joint.parent])
    return owner


def _adjacent(m: mujoco.MjModel, b1: int, b2: int) -> bool:
    """Same rigid body, or parent and child, through fixed joints (MuJoCo's weld ids)."""
    w1, w2 = int(m.body_weldid[b1]), int(m.body_weldid[b2])
    return w1 == w2 or _parent_weld(m, w1) == w2 or _parent_weld(m, w2) == w1


def _parent_weld(m: mujoco.MjModel, weld: int) -> int:
    return int(m.body_weldid[m.body_parentid[weld]])


def _set_joints(
    m: mujoco.MjModel, d: mujoco.MjData, names: Sequence[str], q: Sequence[float]
) -> None:
    for name, value in zip(names, q, strict=True):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = value


def static_plan(model: HandModel, params: PhysicsParams | None = None) -> StaticPlan:
    """The pairs the static check looks at for ``model`` (see :class:`StaticPlan`)."""
    limit = (params or PhysicsParams()).penetration_limit
    scene = SceneSpec((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (0, 0, 0), (0, 0, 0), 0, 1, 1)
    m = hand_spec(model, scene).compile()
    d = mujoco.MjData(m)
    rest = model.rest_positions()
    _set_joints(m, d, list(rest), list(rest.values()))
    mujoco.mj_kinematics(m, d)
    owners = _link_owners(model)
    names = [m.geom(g).name for g in range(m.ngeom)]
    owner = [owners[m.body(int(m.geom_bodyid[g])).name] for g in range(m.ngeom)]
    tips = tuple(n for n in names if n.endswith(TIP_SUFFIX))
    pairs: list[tuple[str, str]] = []
    excluded: list[tuple[str, str]] = []
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            if owner[g1] == owner[g2]:
                continue
            if _adjacent(m, int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])):
                continue
            depth = -mujoco.mj_geomDistance(m, d, g1, g2, 0.0, None)
            if depth > limit:
                excluded.append((names[g1], names[g2]))
            else:
                pairs.append((names[g1], names[g2]))
    boxes = tuple(n for n in names if not n.endswith(TIP_SUFFIX))
    return StaticPlan(boxes, tips, tuple(pairs), tuple(excluded))


def _static_check(
    m: mujoco.MjModel, d: mujoco.MjData, plan: StaticPlan, limit: float
) -> tuple[list[Penetration], float, float]:
    """Penetrations beyond ``limit`` at the posture in ``d``, the deepest found, and the
    largest fingertip-to-box |distance| (0 for an exact contact)."""
    obj = m.geom(OBJECT_BODY).id
    found: list[Penetration] = []
    deepest = 0.0
    for name in plan.object_geoms:
        depth = -mujoco.mj_geomDistance(m, d, m.geom(name).id, obj, 0.0, None)
        deepest = max(deepest, depth)
        if depth > limit:
            found.append(Penetration(name, OBJECT_BODY, depth))
    for a, b in plan.self_pairs:
        depth = -mujoco.mj_geomDistance(m, d, m.geom(a).id, m.geom(b).id, 0.0, None)
        deepest = max(deepest, depth)
        if depth > limit:
            found.append(Penetration(a, b, depth))
    gap = max(
        abs(mujoco.mj_geomDistance(m, d, m.geom(t).id, obj, 0.05, None)) for t in plan.tip_geoms
    )
    return sorted(found, key=lambda p: -p.depth), deepest, gap


# --------------------------------------------------------------------------- dynamics
def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _turn_deg(q0: np.ndarray, q: np.ndarray) -> float:
    c = min(1.0, abs(float(np.dot(q0, q))))
    return math.degrees(2.0 * math.acos(c))


class _Scene:
    """A compiled grasp scene at the grasp posture with the box in place."""

    def __init__(self, model: HandModel, inputs: GraspInputs, params: PhysicsParams) -> None:
        self.model = model
        self.inputs = inputs
        self.params = params
        self.m = grasp_spec(model, inputs.scene(params)).compile()
        self.d = mujoco.MjData(self.m)
        m, d = self.m, self.d
        self.box = m.body(OBJECT_BODY).id
        self.act = [m.actuator(name).id for name in inputs.joint_names]
        _set_joints(m, d, inputs.joint_names, inputs.grasp)
        self.grasp = np.asarray(inputs.grasp)
        self.squeeze = np.asarray(inputs.squeeze)
        d.ctrl[self.act] = self.grasp
        mujoco.mj_forward(m, d)
        self.pos0 = d.xpos[self.box].copy()
        self.quat0 = d.xquat[self.box].copy()

    def run(self, seconds: float, every: int, ramp_from: float | None = None) -> None:
        m, d = self.m, self.d
        steps = round(seconds / m.opt.timestep)
        done = 0
        while done < steps:
            n = min(every, steps - done)
            if ramp_from is not None:
                s = _smoothstep((d.time - ramp_from + n * m.opt.timestep) / self.params.ramp)
                d.ctrl[self.act] = self.grasp + s * (self.squeeze - self.grasp)
            mujoco.mj_step(m, d, n)
            done += n

    def offset(self) -> tuple[float, float]:
        d = self.d
        disp = float(np.linalg.norm(d.xpos[self.box] - self.pos0))
        return disp, _turn_deg(self.quat0, d.xquat[self.box])

    def tips_touching(self) -> tuple[str, ...]:
        m, d = self.m, self.d
        obj = m.geom(OBJECT_BODY).id
        touching = set()
        for c in d.contact[: d.ncon]:
            other = c.geom2 if c.geom1 == obj else c.geom1 if c.geom2 == obj else -1
            if other >= 0 and m.geom(other).name.endswith(TIP_SUFFIX):
                touching.add(m.geom(other).name.removesuffix(TIP_SUFFIX))
        return tuple(r for r in FINGER_ROLES if r in touching)


def _direction(scene: _Scene, state: np.ndarray, gravity: Vec3) -> DirectionResult:
    m, d, p = scene.m, scene.d, scene.params
    mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(m, d)  # setState leaves the poses of the direction before
    m.opt.gravity[:] = [GRAVITY * g for g in gravity]
    every = max(1, round(p.sample_every / m.opt.timestep))
    steps = round(p.duration / m.opt.timestep)
    worst_d, worst_r = scene.offset()
    # A diverging simulation is reset by MuJoCo to where the answer put the box, which would
    # read as held: any reset (in the squeeze before, or here) fails the direction instead.
    for _ in range(0, steps, every):
        mujoco.mj_step(m, d, every)
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number:
            return DirectionResult(False, worst_d, worst_r, unstable=True)
        disp, turn = scene.offset()
        worst_d, worst_r = max(worst_d, disp), max(worst_r, turn)
        if worst_d >= p.displacement_limit or worst_r >= p.rotation_limit_deg:
            return DirectionResult(False, worst_d, worst_r)
    return DirectionResult(True, worst_d, worst_r)


def _direction_reason(name: str, r: DirectionResult, p: PhysicsParams) -> str:
    if r.unstable:
        return f"the simulation diverged under gravity along {name}"
    if r.displacement >= p.displacement_limit:
        return f"slipped along {name}"
    return f"turned {r.rotation_deg:.0f}° under gravity along {name}"


def _reason(
    penetrations: Sequence[Penetration],
    directions: Mapping[str, DirectionResult],
    tips: Sequence[str],
    p: PhysicsParams,
    roles: Sequence[str] = FINGER_ROLES,
) -> str | None:
    parts = []
    if penetrations:
        worst = penetrations[0]
        more = f" (+{len(penetrations) - 1} more)" if len(penetrations) > 1 else ""
        parts.append(
            f"penetration: {worst.geom1} into {worst.geom2} {1000 * worst.depth:.1f} mm{more}"
        )
    failed = [k for k, r in directions.items() if not r.held]
    if failed:
        missing = [r for r in roles if r not in tips]
        if missing:
            parts.append(f"{', '.join(missing)} not touching after the squeeze")
        parts.extend(_direction_reason(k, directions[k], p) for k in failed)
    return "; ".join(parts) or None


def _settle_squeeze(scene: _Scene) -> None:
    """Ramp the targets from the grasp to the squeeze posture, then hold them (no gravity)."""
    p = scene.params
    every = max(1, round(0.005 / scene.m.opt.timestep))
    scene.m.opt.gravity[:] = 0.0
    scene.run(p.ramp, every, ramp_from=scene.d.time)
    scene.d.ctrl[scene.act] = scene.squeeze
    scene.run(p.settle, every)


def check_grasp(
    model: HandModel,
    inputs: GraspInputs,
    params: PhysicsParams | None = None,
    plan: StaticPlan | None = None,
) -> GraspPhysics:
    """The physics check of one grasp (module docstring); ``plan`` from :func:`static_plan`
    saves deriving it again for every grasp when many of one hand are checked."""
    start = time.perf_counter()
    p = params or PhysicsParams()
    plan = plan or static_plan(model, p)
    scene = _Scene(model, inputs, p)
    penetrations, deepest, gap = _static_check(scene.m, scene.d, plan, p.penetration_limit)
    _settle_squeeze(scene)
    shift, turn = scene.offset()
    tips = scene.tips_touching()
    _, squeezed, _ = _static_check(scene.m, scene.d, plan, p.penetration_limit)
    state = np.empty(mujoco.mj_stateSize(scene.m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(scene.m, scene.d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    directions = {k: _direction(scene, state, g) for k, g in DIRECTIONS.items()}
    held = all(r.held for r in directions.values())
    return GraspPhysics(
        height=inputs.height, width=inputs.width, region=inputs.region, held=held,
        static_ok=not penetrations, directions=directions, penetration=deepest,
        penetrations=tuple(penetrations), squeeze_shift=shift, squeeze_turn_deg=turn,
        tips_in_contact=tips, tip_gap=gap, squeezed_penetration=squeezed,
        reason=_reason(penetrations, directions, tips, p, inputs.roles),
        seconds=time.perf_counter() - start,
    )  # fmt: skip


# --------------------------------------------------------------------------- many grasps
def check_grasps(
    model: HandModel,
    grasps: Iterable[GraspInputs],
    params: PhysicsParams | None = None,
    workers: int | None = 1,
    progress: Callable[[float], None] | None = None,
) -> list[GraspPhysics]:
    """:func:`check_grasp` for many grasps of one hand, in order. ``workers`` > 1 (None: one
    per core) runs them on the build's process pool (``offline.workers``); the cost of one grasp
    is measured by ``bench/bench_physics.py`` (docs/performance.md). ``progress(fraction)``
    after each grasp."""
    p = params or PhysicsParams()
    plan = static_plan(model, p)
    items = list(grasps)
    report = progress or (lambda fraction: None)
    count = min(workers or os.cpu_count() or 1, len(items))
    if count <= 1:
        out = []
        for k, g in enumerate(items, start=1):
            out.append(check_grasp(model, g, p, plan))
            report(k / len(items))
        return out
    pool = build_pool(count)
    try:
        futures = [pool.submit(check_grasp, model, g, p, plan) for g in items]
        results = []
        for k, future in enumerate(futures, start=1):
            results.append(future.result())
            report(k / len(items))
        return results
    finally:
        stop(pool)


# --------------------------------------------------------------------------- rendering
GL_BACKENDS = ("egl", "osmesa")  # headless OpenGL for MuJoCo's renderer, in this order


class RenderUnavailable(RuntimeError):
    """No headless OpenGL backend worked (the messages of each attempt)."""


def render_grasp(
    model: HandModel,
    inputs: GraspInputs,
    params: PhysicsParams | None = None,
    *,
    width: int = 960,
    height: int = 720,
    view: tuple[float, float, float] = (55.0, -22.0, 0.38),
    timeout: float = 120.0,
) -> bytes:
    """A PNG of the grasp after the squeeze settled (no gravity), MuJoCo's offscreen renderer;
    ``view``: the camera's azimuth and elevation (deg) and distance (m) to the point between
    the box and the wrist.

    MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is first imported, so the
    rendering runs in a fresh interpreter per backend tried (:data:`GL_BACKENDS`);
    :class:`RenderUnavailable` when none works; :class:`offline.extras.MissingExtra` without
    the report extra.
    """
    require_figures("render_grasp")  # the PNG is written by matplotlib (the report extra)
    payload = pickle.dumps((model, inputs, params or PhysicsParams(), width, height, view))
    root = str(Path(__file__).resolve().parent.parent)
    errors = []
    for backend in GL_BACKENDS:
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        try:
            done = subprocess.run(
                [sys.executable, "-c", "from offline.physics import _render_main; _render_main()"],
                input=payload, capture_output=True, env=env, timeout=timeout, check=False,
            )  # fmt: skip
        except subprocess.TimeoutExpired:
            errors.append(f"{backend}: timed out")
            continue
        if done.returncode == 0 and done.stdout.startswith(b"\x89PNG"):
            return done.stdout
        lines = done.stderr.decode(errors="replace").strip().splitlines()
        errors.append(f"{backend}: {lines[-1] if lines else f'exit {done.returncode}'}")
    raise RenderUnavailable("; ".join(errors))


def _render_main() -> None:
    """The rendering interpreter: pickled arguments on stdin, the PNG on stdout."""
    model, inputs, params, width, height, view = pickle.loads(sys.stdin.buffer.read())
    sys.stdout.buffer.write(_render_png(model, inputs, params, width, height, view))


def _render_png(
    model: HandModel,
    inputs: GraspInputs,
    params: PhysicsParams,
    width: int,
    height: int,
    view: tuple[float, float, float],
) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image

    scene = _Scene(model, inputs, params)
    _settle_squeeze(scene)
    m, d = scene.m, scene.d
    m.vis.global_.offwidth = max(width, int(m.vis.global_.offwidth))
    m.vis.global_.offheight = max(height, int(m.vis.global_.offheight))
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = 0.5 * (d.xpos[scene.box] + np.asarray(inputs.wrist_pos))
    camera.azimuth, camera.elevation, camera.distance = view
    with mujoco.Renderer(m, height, width) as renderer:
        renderer.update_scene(d, camera)
        image = renderer.render()
    buffer = io.BytesIO()
    matplotlib.image.imsave(buffer, image, format="png")
    return buffer.getvalue()


__all__ = [
    "DIRECTIONS",
    "DirectionResult",
    "GraspInputs",
    "GraspPhysics",
    "Penetration",
    "PhysicsParams",
    "RenderUnavailable",
    "StaticPlan",
    "check_grasp",
    "check_grasps",
    "render_grasp",
    "static_plan",
]
