"""The scene model: primitives, materials, humans and the flat arrays the ray caster reads.

Everything is in the world frame (ENU metres, z up from the floor; see :mod:`flight.camera`).
Obstacles are boxes that may be rotated about z (walls, crates, tables, signboards, shelves),
vertical capped cylinders (poles, ceiling-fan discs, human bodies) and spheres (human heads). The
floor and the ceiling are horizontal planes: they are drawn, but they are not obstacles (the
reward's ``d`` ignores them).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

Vec2 = tuple[float, float]
Vec3 = tuple[float, float, float]


class Texture(enum.IntEnum):
    """Procedural textures. Ids >= 100 are the *shift* set, used only by the Shift-* worlds."""

    PLAIN = 0
    CHECKER = 1
    STRIPES = 2
    BRICK = 3
    NOISE = 4
    WOOD = 5
    TILES = 6
    MARBLE = 100
    DOTS = 101
    WAVES = 102
    HEX = 103


SHIFT_TEXTURES = frozenset(t for t in Texture if t >= 100)


class PrimType(enum.IntEnum):
    """Primitive kinds in the compiled array."""

    BOX = 0
    CYLINDER = 1
    SPHERE = 2


@dataclass(frozen=True)
class Material:
    """Surface appearance: base colour (linear RGB in 0..1), texture and its scale."""

    color: Vec3 = (0.7, 0.7, 0.7)
    texture: Texture = Texture.PLAIN
    scale_m: float = 0.5
    """Period of the texture pattern (m)."""


@dataclass(frozen=True)
class Box:
    """A box with edges along its own axes, rotated by ``yaw_deg`` about z."""

    center: Vec3
    size: Vec3
    """Full extents (m) along the box's own x, y, z."""
    yaw_deg: float = 0.0
    material: Material = field(default_factory=Material)
    kind: str = "box"
    """What it depicts: wall, box, table, signboard, shelf, ... (for maps and reviews only)."""


@dataclass(frozen=True)
class Cylinder:
    """A vertical capped cylinder from ``z_min`` to ``z_max``."""

    center: Vec2
    radius: float
    z_min: float
    z_max: float
    material: Material = field(default_factory=Material)
    kind: str = "pole"


@dataclass(frozen=True)
class Sphere:
    """A sphere."""

    center: Vec3
    radius: float
    material: Material = field(default_factory=Material)
    kind: str = "sphere"


@dataclass(frozen=True)
class Human:
    """A walking person: a body cylinder with a head sphere, random-walking at ``speed_m_s``.

    People do not avoid the drone (as in the paper's cafe).
    """

    start: Vec2
    speed_m_s: float = 1.2
    height_m: float = 1.75
    body_radius_m: float = 0.22
    head_radius_m: float = 0.11
    material: Material = field(default_factory=lambda: Material((0.6, 0.25, 0.2), Texture.STRIPES, 0.15))
    skin: Material = field(default_factory=lambda: Material((0.85, 0.65, 0.5), Texture.PLAIN, 0.5))

    def primitives_at(self, x: float, y: float) -> tuple[Cylinder, Sphere]:
        """The body and head of this person standing at (x, y)."""
        head_z = self.height_m - self.head_radius_m
        body_top = head_z - self.head_radius_m * 0.9
        body = Cylinder((x, y), self.body_radius_m, 0.0, body_top, self.material, "human")
        head = Sphere((x, y, head_z), self.head_radius_m, self.skin, "human")
        return body, head


@dataclass(frozen=True)
class Region:
    """An axis-aligned spawn region with a yaw range (rad)."""

    x: Vec2
    y: Vec2
    yaw: Vec2 = (-math.pi, math.pi)


@dataclass(frozen=True)
class Goal:
    """A goal disc (the energy hallway ends when the drone is within ``radius_m`` of it)."""

    x: float
    y: float
    radius_m: float = 0.75


@dataclass(frozen=True)
class Lighting:
    """A directional light plus ambient term (Lambert shading)."""

    direction: Vec3 = (0.3, 0.5, 1.0)
    """Direction *towards* the light (need not be unit length)."""
    ambient: float = 0.35
    color: Vec3 = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class World:
    """A whole world: what a TOML world file holds."""

    name: str
    boxes: tuple[Box, ...] = ()
    cylinders: tuple[Cylinder, ...] = ()
    spheres: tuple[Sphere, ...] = ()
    humans: tuple[Human, ...] = ()
    spawn: Region = field(default_factory=lambda: Region((-1.0, 1.0), (-1.0, 1.0)))
    goal: Goal | None = None
    floor_z: float = 0.0
    ceiling_z: float = 3.0
    floor: Material = field(default_factory=lambda: Material((0.45, 0.42, 0.4), Texture.TILES, 1.0))
    ceiling: Material = field(default_factory=lambda: Material((0.9, 0.9, 0.88), Texture.PLAIN, 1.0))
    lighting: Lighting = field(default_factory=Lighting)
    generator: str = ""
    seed: int = 0
    description: str = ""

    @property
    def static_primitives(self) -> tuple[Box | Cylinder | Sphere, ...]:
        """Boxes, then cylinders, then spheres: the row order of :func:`compile_primitives` (and so of
        the ray caster's static hit rows)."""
        return (*self.boxes, *self.cylinders, *self.spheres)

    @property
    def static_primitive_count(self) -> int:
        """Boxes + cylinders + spheres (humans excluded)."""
        return len(self.boxes) + len(self.cylinders) + len(self.spheres)

    @property
    def primitive_count(self) -> int:
        """All primitives, with two per human (body and head)."""
        return self.static_primitive_count + 2 * len(self.humans)

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of all static geometry (for maps and grids)."""
        if self.static_primitive_count == 0:
            sx, sy = self.spawn.x, self.spawn.y
            return (sx[0] - 5, sx[1] + 5, sy[0] - 5, sy[1] + 5)
        arr = compile_primitives(self.boxes, self.cylinders, self.spheres)
        lo = arr[:, C_AABB_MIN : C_AABB_MIN + 2].min(axis=0)
        hi = arr[:, C_AABB_MAX : C_AABB_MAX + 2].max(axis=0)
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))


# ---- the compiled layout --------------------------------------------------------------------
# One row per primitive, float64. The ray caster, the distance query and the grid read only this.
C_TYPE = 0  # PrimType
C_CENTER = 1  # 1..3: x, y, z (cylinder: z is the middle of z_min..z_max)
C_HALF = 4  # 4..6: box half extents; cylinder (r, r, half height); sphere (r, r, r)
C_COS = 7  # cos(yaw) of a box (1 otherwise)
C_SIN = 8  # sin(yaw) of a box (0 otherwise)
C_COLOR = 9  # 9..11: linear RGB 0..1
C_TEXTURE = 12  # Texture id
C_TEX_SCALE = 13  # texture period (m)
C_AABB_MIN = 14  # 14..16: axis-aligned bounds
C_AABB_MAX = 17  # 17..19
N_COLS = 20


def _row(kind: PrimType, center: Vec3, half: Vec3, yaw_rad: float, mat: Material) -> FloatArray:
    row = np.zeros(N_COLS, dtype=np.float64)
    row[C_TYPE] = float(kind)
    row[C_CENTER : C_CENTER + 3] = center
    row[C_HALF : C_HALF + 3] = half
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    row[C_COS], row[C_SIN] = c, s
    row[C_COLOR : C_COLOR + 3] = mat.color
    row[C_TEXTURE] = float(int(mat.texture))
    row[C_TEX_SCALE] = mat.scale_m
    if kind is PrimType.BOX:
        ex = abs(c) * half[0] + abs(s) * half[1]
        ey = abs(s) * half[0] + abs(c) * half[1]
        ext = (ex, ey, half[2])
    else:
        ext = (half[0], half[1], half[2])
    row[C_AABB_MIN : C_AABB_MIN + 3] = np.asarray(center) - np.asarray(ext)
    row[C_AABB_MAX : C_AABB_MAX + 3] = np.asarray(center) + np.asarray(ext)
    return row


def box_row(b: Box) -> FloatArray:
    """Compiled row of a box."""
    half = (b.size[0] / 2.0, b.size[1] / 2.0, b.size[2] / 2.0)
    return _row(PrimType.BOX, b.center, half, math.radians(b.yaw_deg), b.material)


def cylinder_row(c: Cylinder) -> FloatArray:
    """Compiled row of a cylinder."""
    zc = (c.z_min + c.z_max) / 2.0
    hz = (c.z_max - c.z_min) / 2.0
    return _row(PrimType.CYLINDER, (c.center[0], c.center[1], zc), (c.radius, c.radius, hz), 0.0, c.material)


def sphere_row(s: Sphere) -> FloatArray:
    """Compiled row of a sphere."""
    r = s.radius
    return _row(PrimType.SPHERE, s.center, (r, r, r), 0.0, s.material)


def compile_primitives(
    boxes: tuple[Box, ...] | list[Box] = (),
    cylinders: tuple[Cylinder, ...] | list[Cylinder] = (),
    spheres: tuple[Sphere, ...] | list[Sphere] = (),
) -> FloatArray:
    """(N, N_COLS) array of the given primitives (boxes, then cylinders, then spheres)."""
    rows = [box_row(b) for b in boxes] + [cylinder_row(c) for c in cylinders] + [sphere_row(s) for s in spheres]
    if not rows:
        return np.zeros((0, N_COLS), dtype=np.float64)
    return np.stack(rows).astype(np.float64)


def planes_array(world: World) -> FloatArray:
    """(2, 6) rows for the floor and the ceiling: z, normal_z, r, g, b, texture, with scale appended.

    Layout per row: [z, normal_z, r, g, b, texture_id, texture_scale].
    """
    rows = []
    for z, nz, m in ((world.floor_z, 1.0, world.floor), (world.ceiling_z, -1.0, world.ceiling)):
        rows.append([z, nz, *m.color, float(int(m.texture)), m.scale_m])
    return np.asarray(rows, dtype=np.float64)


def light_array(world: World) -> FloatArray:
    """(7,) unit direction towards the light, ambient, colour."""
    d = np.asarray(world.lighting.direction, dtype=np.float64)
    n = float(np.linalg.norm(d))
    d = d / n if n > 0 else np.array([0.0, 0.0, 1.0])
    return np.array([*d, world.lighting.ambient, *world.lighting.color], dtype=np.float64)
