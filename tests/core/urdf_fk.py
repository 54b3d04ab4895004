"""An independent forward kinematics of a hand: its URDF file read by yourdfpy.

Nothing here goes through the project's model, importer or kernels: link poses, joint limits,
joint axes and collision geometry are yourdfpy's reading of the URDF. The hand model only
supplies what the URDF cannot say (which link carries which fingertip sphere, finger roles).
"""

from __future__ import annotations

import io
import json
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
import yourdfpy

# Load the kinematics only: LEAP's URDF names mesh files that are not shipped.
LOAD = {
    "load_meshes": False,
    "build_scene_graph": True,
    "load_collision_meshes": False,
    "build_collision_scene_graph": False,
}
_GEOMETRY_WITH_FILES = re.compile(r"<visual\b.*?</visual>|<mesh\b[^>]*/>", re.DOTALL)


@dataclass(frozen=True)
class UrdfBox:
    """A ``<box>`` collision: full edge lengths ``size``, its pose ``origin`` in ``link``."""

    link: str
    size: np.ndarray  # (3,)
    origin: np.ndarray  # (4, 4)


@dataclass(frozen=True)
class UrdfSphere:
    link: str
    radius: float
    centre: np.ndarray  # (3,) in the link frame


class UrdfKinematics:
    """yourdfpy's forward kinematics of one URDF; poses are in the URDF root link's frame."""

    def __init__(self, urdf: yourdfpy.URDF) -> None:
        self.urdf = urdf
        self.root: str = urdf.base_link
        self.links: list[str] = list(urdf.link_map)
        self.actuated: list[str] = list(urdf.actuated_joint_names)

    def limits(self, joint: str) -> tuple[float, float]:
        limit = self.urdf.joint_map[joint].limit
        return float(limit.lower), float(limit.upper)

    def child(self, joint: str) -> str:
        return str(self.urdf.joint_map[joint].child)

    def axis(self, joint: str) -> np.ndarray:
        """The joint's axis in its child link's frame."""
        a = np.asarray(self.urdf.joint_map[joint].axis, dtype=float)
        return a / np.linalg.norm(a)

    def poses(self, cfg: Mapping[str, float]) -> dict[str, np.ndarray]:
        """4x4 pose of every link in the root frame; ``cfg`` must name every actuated joint."""
        missing = set(self.actuated) - set(cfg)
        extra = set(cfg) - set(self.actuated)
        assert not missing and not extra, f"joints missing {missing}, not in the URDF {extra}"
        self.urdf.update_cfg({name: float(cfg[name]) for name in self.actuated})
        return {
            link: np.array(self.urdf.get_transform(frame_to=link, frame_from=self.root))
            for link in self.links
        }

    def boxes(self) -> list[UrdfBox]:
        out = []
        for name, link in self.urdf.link_map.items():
            for c in link.collisions:
                if c.geometry.box is not None:
                    origin = np.eye(4) if c.origin is None else np.asarray(c.origin, dtype=float)
                    out.append(UrdfBox(name, np.asarray(c.geometry.box.size, float), origin))
        return out

    def spheres(self) -> list[UrdfSphere]:
        out = []
        for name, link in self.urdf.link_map.items():
            for c in link.collisions:
                if c.geometry.sphere is not None:
                    origin = np.eye(4) if c.origin is None else np.asarray(c.origin, dtype=float)
                    out.append(UrdfSphere(name, float(c.geometry.sphere.radius), origin[:3, 3]))
        return out

    def mesh_links(self) -> set[str]:
        """Links with a collision that is not a box or a sphere (a mesh, a cylinder)."""
        return {
            name
            for name, link in self.urdf.link_map.items()
            for c in link.collisions
            if c.geometry.box is None and c.geometry.sphere is None
        }


def load_urdf_file(path: Path) -> UrdfKinematics:
    """Load a URDF file without its meshes; if yourdfpy still wants them, from a copy without
    ``<visual>`` and ``<mesh>`` elements."""
    try:
        return UrdfKinematics(yourdfpy.URDF.load(str(path), **LOAD))
    except (OSError, ValueError):
        stripped = _GEOMETRY_WITH_FILES.sub("", path.read_text())
        with tempfile.TemporaryDirectory() as tmp:
            copy = Path(tmp) / path.name
            copy.write_text(stripped)
            return UrdfKinematics(yourdfpy.URDF.load(str(copy), **LOAD))


def load_urdf_text(text: str) -> UrdfKinematics:
    """Load URDF text (e.g. :func:`service.core.hand.urdf.urdf_from_hand`'s: no meshes)."""
    return UrdfKinematics(yourdfpy.URDF.load(io.BytesIO(text.encode()), **LOAD))


def shipped_urdf_name(hand: str) -> str:
    """The URDF file a shipped hand's mapping names."""
    folder = resources.files("service.hands") / hand
    return str(json.loads(folder.joinpath("mapping.json").read_text())["urdf"])


@cache
def shipped_kinematics(hand: str) -> UrdfKinematics:
    """yourdfpy on the URDF file shipped in ``service/hands/<hand>/`` (cached per process)."""
    traversable = resources.files("service.hands") / hand / shipped_urdf_name(hand)
    with resources.as_file(traversable) as path:
        return load_urdf_file(Path(path))
