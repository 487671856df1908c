"""Named world generators: a :class:`sim.scene.World` from a seed and a few parameters.

``generate(name, seed, **params)`` calls one of the generators in :data:`GENERATORS`:

* :func:`hallway` -- a straight hallway, wide or narrow, closed at both ends, optionally with
  pilasters and a few obstacles against its walls.
* :func:`turns_hallway` -- the energy hallway: straight with two 45-degree turns, a goal after the
  second, the spawn at the beginning facing along it.
* :func:`room` -- an enclosed area with scattered static obstacles of varied size and shape (crates,
  cabinets, pillars, poles, columns, plants) and horizontal structures (tables, high tables,
  signboards, shelves, ceiling-fan discs) that cut through the flight band.
* :func:`maze` -- a maze of narrow pathways (1.5-2.5 m) and no scattered obstacles.
* :func:`poles` -- a small enclosed area with poles (and a few square pillars).
* :func:`cafe` -- a cafe: tables with chair-like boxes, high tables with stools, a counter, plants,
  fans, and walking people (:class:`sim.scene.Human`).

Conventions. The floor is z = 0 and the ceiling is at 2.8-3.5 m. Every world is enclosed by walls
(hallways are closed at their ends), so a straight flight always ends at an obstacle. The drone
flies at 1.2 m, in the band 0.9-1.5 m (:data:`FLIGHT_BAND`); horizontal structures
(:data:`HORIZONTAL_KINDS`) have a part in that band. No primitive, and no person's start, lies within
:data:`SPAWN_CLEARANCE_M` of any point of the spawn region at any height in the band (checked with
:func:`clearance` before a world is returned).

Determinism. Every random number comes from :class:`Rng`, which is built on ``random.Random.random``
(whose sequence Python guarantees across versions), and every coordinate is rounded (to 1 mm,
angles to 0.01 deg, colours to 0.001), so the same seed and parameters give the same world on any
machine. Layout and appearance use separate streams: changing ``texture_set`` or ``lighting``
keeps the layout.

Appearance. ``texture_set`` is ``"default"`` (textures with ids < 100), ``"plain"`` (untextured) or
``"shift"`` (only :data:`sim.scene.SHIFT_TEXTURES`, for every surface including people and the
floor); ``lighting`` is ``"auto"`` (``"shift"`` with the shift set, else ``"random"``),
``"default"`` (the :class:`sim.scene.Lighting` default), ``"random"`` (a light from above, near-white,
ambient 0.28-0.45) or ``"shift"`` (coloured, dim, low-angle). No world but a shift one uses shift
textures.

Size-like parameters accept a number or a ``(low, high)`` range sampled from the seed.
"""

from __future__ import annotations

import inspect
import math
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from sim.scene import (
    C_CENTER,
    C_COS,
    C_HALF,
    C_SIN,
    C_TYPE,
    SHIFT_TEXTURES,
    Box,
    Cylinder,
    Goal,
    Human,
    Lighting,
    Material,
    PrimType,
    Region,
    Sphere,
    Texture,
    World,
    compile_primitives,
)

FloatArray = npt.NDArray[np.float64]
T = TypeVar("T")
Span = float | tuple[float, float]
"""A number, or a ``(low, high)`` range drawn uniformly from the seed."""

FLIGHT_Z = 1.2
"""Altitude the drone holds (m)."""
FLIGHT_BAND = (0.9, 1.5)
"""Heights the drone's body may occupy (1.2 +- 0.3 m)."""
DRONE_RADIUS_M = 0.292
SPAWN_CLEARANCE_M = 1.0
"""No obstacle within this distance of any spawn point (at any height of the flight band)."""
HORIZONTAL_KINDS = frozenset({"table", "high_table", "signboard", "shelf", "fan", "counter"})
"""``kind`` of the horizontal structures (table tops, boards, fan discs)."""
TEXTURE_SETS = ("default", "plain", "shift")
LIGHTINGS = ("auto", "default", "random", "shift")

_NORMAL_TEXTURES = tuple(t for t in Texture if t not in SHIFT_TEXTURES)
_SHIFT_TEXTURES = tuple(t for t in Texture if t in SHIFT_TEXTURES)
WALL_TEXTURES = (Texture.PLAIN, Texture.BRICK, Texture.NOISE, Texture.STRIPES, Texture.TILES)
"""What a wall's material draws its texture from, each equally likely (the default texture set)."""
WALL_PERIOD_RANGE_M = (0.3, 1.2)
"""A wall texture's period (m), drawn uniformly: a wall that fills the frame cannot show its distance
apart from this period (the depth evaluation's scale-ambiguity ceiling uses both)."""
_WALL_T = 0.2
"""Enclosure wall thickness (m)."""
_OVERLAP = 0.004
"""Adjacent wall panels overlap by this much, so no ray slips between them."""


# ---- random numbers --------------------------------------------------------------------------


class Rng:
    """A small, version-stable random source (only ``random.Random.random`` is used)."""

    def __init__(self, seed: int, stream: str = "layout") -> None:
        self._r = random.Random(f"{stream}:{seed}")

    def random(self) -> float:
        """Uniform in [0, 1)."""
        return self._r.random()

    def uniform(self, lo: float, hi: float) -> float:
        """Uniform in [lo, hi)."""
        return lo + (hi - lo) * self._r.random()

    def span(self, value: Span) -> float:
        """``value`` itself, or a draw from the ``(low, high)`` range."""
        if isinstance(value, tuple | list):
            return self.uniform(float(value[0]), float(value[1]))
        return float(value)

    def integer(self, lo: int, hi: int) -> int:
        """Uniform integer in lo..hi inclusive."""
        return lo + min(int(self._r.random() * (hi - lo + 1)), hi - lo)

    def choice(self, seq: Sequence[T]) -> T:
        """One element."""
        return seq[self.integer(0, len(seq) - 1)]

    def weighted(self, items: Sequence[tuple[T, float]]) -> T:
        """One element of ``(item, weight)`` pairs, by weight."""
        total = sum(w for _, w in items)
        u = self._r.random() * total
        for item, w in items:
            u -= w
            if u < 0.0:
                return item
        return items[-1][0]

    def chance(self, p: float) -> bool:
        """True with probability ``p``."""
        return self._r.random() < p

    def shuffle(self, items: list[T]) -> None:
        """Fisher-Yates, in place."""
        for i in range(len(items) - 1, 0, -1):
            j = self.integer(0, i)
            items[i], items[j] = items[j], items[i]


def _r3(v: float) -> float:
    return round(float(v), 3) + 0.0  # + 0.0 turns -0.0 into 0.0


# ---- appearance ------------------------------------------------------------------------------

_WALL_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.85, 0.83, 0.78),
    (0.75, 0.80, 0.85),
    (0.80, 0.74, 0.60),
    (0.60, 0.66, 0.60),
    (0.70, 0.45, 0.35),
    (0.52, 0.52, 0.56),
    (0.92, 0.92, 0.92),
    (0.55, 0.60, 0.75),
    (0.80, 0.68, 0.72),
    (0.45, 0.36, 0.30),
    (0.66, 0.72, 0.52),
    (0.30, 0.34, 0.42),
)
_OBJECT_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.70, 0.15, 0.12),
    (0.15, 0.30, 0.70),
    (0.20, 0.55, 0.25),
    (0.85, 0.75, 0.20),
    (0.85, 0.45, 0.10),
    (0.55, 0.38, 0.20),
    (0.35, 0.22, 0.12),
    (0.10, 0.10, 0.11),
    (0.90, 0.90, 0.88),
    (0.50, 0.50, 0.50),
    (0.10, 0.50, 0.50),
    (0.45, 0.20, 0.55),
    (0.60, 0.62, 0.65),
    (0.65, 0.50, 0.30),
    (0.25, 0.25, 0.35),
    (0.80, 0.30, 0.50),
)
_CLOTHES_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.60, 0.25, 0.20),
    (0.15, 0.20, 0.45),
    (0.10, 0.10, 0.10),
    (0.85, 0.85, 0.80),
    (0.25, 0.45, 0.25),
    (0.70, 0.60, 0.20),
    (0.45, 0.30, 0.50),
    (0.35, 0.35, 0.38),
)
_SKIN_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.85, 0.65, 0.50),
    (0.70, 0.50, 0.35),
    (0.50, 0.33, 0.22),
    (0.33, 0.22, 0.15),
    (0.92, 0.76, 0.64),
)
# floorings from asphalt to artificial turf: (colour, texture, scale)
_FLOORS: tuple[tuple[tuple[float, float, float], Texture, float], ...] = (
    ((0.13, 0.13, 0.14), Texture.NOISE, 0.3),  # asphalt
    ((0.12, 0.38, 0.10), Texture.NOISE, 0.1),  # artificial turf
    ((0.50, 0.34, 0.18), Texture.WOOD, 0.8),  # parquet
    ((0.55, 0.55, 0.52), Texture.TILES, 0.6),  # tiles
    ((0.70, 0.70, 0.70), Texture.CHECKER, 1.0),  # chequered
    ((0.48, 0.47, 0.45), Texture.NOISE, 1.0),  # concrete
    ((0.35, 0.20, 0.22), Texture.STRIPES, 0.15),  # carpet
    ((0.45, 0.42, 0.40), Texture.TILES, 1.0),  # large tiles
)
FLOOR_NAMES = ("asphalt", "turf", "parquet", "tiles", "checker", "concrete", "carpet", "large_tiles")
"""Names of the :data:`_FLOORS` entries, in order (a catalog spec's ``floor`` picks one)."""


def floor_material(name: str, seed: int) -> Material:
    """Flooring ``name`` of the table, colour and scale jittered from ``seed`` as a drawn floor's are.

    The catalog uses it to make a world's floor a given entry, so the depth-training worlds cover
    every flooring of the table (24 random draws had missed the turf)."""
    if name not in FLOOR_NAMES:
        raise ValueError(f"unknown floor {name!r}; floors: {', '.join(FLOOR_NAMES)}")
    color, texture, scale = _FLOORS[FLOOR_NAMES.index(name)]
    rng = Rng(seed, "floor")
    c = [min(1.0, max(0.0, v + rng.uniform(-0.04, 0.04))) for v in color]
    return Material((round(c[0], 3), round(c[1], 3), round(c[2], 3)), texture, round(scale * rng.uniform(0.8, 1.25), 2))


_CEILINGS: tuple[tuple[tuple[float, float, float], Texture, float], ...] = (
    ((0.90, 0.90, 0.88), Texture.PLAIN, 1.0),
    ((0.85, 0.85, 0.82), Texture.TILES, 0.6),
    ((0.70, 0.70, 0.72), Texture.NOISE, 1.0),
    ((0.60, 0.50, 0.40), Texture.WOOD, 1.0),
)
_SHIFT_LIGHT_COLORS: tuple[tuple[float, float, float], ...] = (
    (1.00, 0.55, 0.30),
    (0.45, 0.60, 1.00),
    (0.50, 1.00, 0.55),
    (1.00, 0.45, 0.80),
    (0.95, 0.85, 0.35),
)


class _Look:
    """Materials and lighting of one world, drawn from the appearance stream."""

    def __init__(self, seed: int, texture_set: str) -> None:
        if texture_set not in TEXTURE_SETS:
            raise ValueError(f"texture_set must be one of {TEXTURE_SETS}, got {texture_set!r}")
        self.rng = Rng(seed, "look")
        self.texture_set = texture_set

    def texture(self, preferred: Sequence[Texture] = _NORMAL_TEXTURES) -> Texture:
        if self.texture_set == "shift":
            return self.rng.choice(_SHIFT_TEXTURES)
        if self.texture_set == "plain":
            return Texture.PLAIN
        return self.rng.choice(preferred)

    def color(
        self, palette: Sequence[tuple[float, float, float]], jitter: float = 0.05
    ) -> tuple[float, float, float]:
        base = self.rng.choice(palette)
        c = [min(1.0, max(0.0, v + self.rng.uniform(-jitter, jitter))) for v in base]
        return (round(c[0], 3), round(c[1], 3), round(c[2], 3))

    def material(
        self,
        palette: Sequence[tuple[float, float, float]] = _OBJECT_COLORS,
        textures: Sequence[Texture] = _NORMAL_TEXTURES,
        scale: tuple[float, float] = (0.15, 0.8),
    ) -> Material:
        color = self.color(palette)
        return Material(color, self.texture(textures), round(self.rng.uniform(*scale), 2))

    def wall(self) -> Material:
        return self.material(_WALL_COLORS, WALL_TEXTURES, WALL_PERIOD_RANGE_M)

    def plane(self, table: Sequence[tuple[tuple[float, float, float], Texture, float]]) -> Material:
        color, texture, scale = self.rng.choice(table)
        c = self.color((color,), 0.04)
        if self.texture_set == "shift":
            texture = self.rng.choice(_SHIFT_TEXTURES)
        elif self.texture_set == "plain":
            texture = Texture.PLAIN
        return Material(c, texture, round(scale * self.rng.uniform(0.8, 1.25), 2))

    def human(self) -> tuple[Material, Material]:
        clothes = self.material(
            _CLOTHES_COLORS, (Texture.STRIPES, Texture.PLAIN, Texture.CHECKER, Texture.NOISE)
        )
        clothes = replace(clothes, scale_m=round(self.rng.uniform(0.08, 0.25), 2))
        skin_tex = self.rng.choice(_SHIFT_TEXTURES) if self.texture_set == "shift" else Texture.PLAIN
        skin = Material(self.color(_SKIN_COLORS, 0.03), skin_tex, 0.5)
        return clothes, skin

    def lighting(self, mode: str) -> Lighting:
        if mode not in LIGHTINGS:
            raise ValueError(f"lighting must be one of {LIGHTINGS}, got {mode!r}")
        if mode == "auto":
            mode = "shift" if self.texture_set == "shift" else "random"
        rng = self.rng
        if mode == "default":
            return Lighting()
        az = rng.uniform(-math.pi, math.pi)
        if mode == "random":
            el = math.radians(rng.uniform(45.0, 80.0))
            color = (
                round(rng.uniform(0.9, 1.0), 3),
                round(rng.uniform(0.9, 1.0), 3),
                round(rng.uniform(0.88, 1.0), 3),
            )
            ambient = round(rng.uniform(0.28, 0.45), 3)
        else:  # shift: coloured, dim, low-angle
            el = math.radians(rng.uniform(6.0, 22.0))
            color = self.color(_SHIFT_LIGHT_COLORS, 0.05)
            ambient = round(rng.uniform(0.10, 0.20), 3)
        direction = (
            _r3(math.cos(el) * math.cos(az)),
            _r3(math.cos(el) * math.sin(az)),
            _r3(math.sin(el)),
        )
        return Lighting(direction, ambient, color)


# ---- building --------------------------------------------------------------------------------

Prim = Box | Cylinder | Sphere


@dataclass(frozen=True)
class _Object:
    """An obstacle in its own frame (origin at its footprint centre) with its footprint half extents."""

    prims: tuple[Prim, ...]
    hx: float
    hy: float


@dataclass(frozen=True)
class _Rect:
    """An oriented footprint rectangle."""

    x: float
    y: float
    hx: float
    hy: float
    yaw: float
    """rad"""

    def corners(self, grow: float = 0.0) -> list[tuple[float, float]]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.hx + grow, self.hy + grow
        return [
            (self.x + c * ax - s * ay, self.y + s * ax + c * ay)
            for ax, ay in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        ]

    def overlaps(self, other: _Rect, gap: float) -> bool:
        """True when the rectangles, each grown by ``gap / 2``, intersect (separating-axis test)."""
        g = gap / 2.0
        if (
            math.hypot(self.x - other.x, self.y - other.y)
            > math.hypot(self.hx, self.hy) + math.hypot(other.hx, other.hy) + gap
        ):
            return False
        a, b = self.corners(g), other.corners(g)
        for yaw in (self.yaw, other.yaw):
            for ax, ay in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
                pa = [px * ax + py * ay for px, py in a]
                pb = [px * ax + py * ay for px, py in b]
                if max(pa) < min(pb) or max(pb) < min(pa):
                    return False
        return True


def _place(obj: _Object, x: float, y: float, yaw_deg: float) -> list[Prim]:
    """The object's primitives moved to (x, y) and turned by ``yaw_deg``, coordinates rounded."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    out: list[Prim] = []
    for p in obj.prims:
        if isinstance(p, Box):
            lx, ly, lz = p.center
            yaw = (p.yaw_deg + yaw_deg + 180.0) % 360.0 - 180.0
            out.append(
                Box(
                    (_r3(x + c * lx - s * ly), _r3(y + s * lx + c * ly), _r3(lz)),
                    (_r3(p.size[0]), _r3(p.size[1]), _r3(p.size[2])),
                    round(yaw, 2) + 0.0,
                    p.material,
                    p.kind,
                )
            )
        elif isinstance(p, Cylinder):
            lx, ly = p.center
            out.append(
                Cylinder(
                    (_r3(x + c * lx - s * ly), _r3(y + s * lx + c * ly)),
                    _r3(p.radius),
                    _r3(p.z_min),
                    _r3(p.z_max),
                    p.material,
                    p.kind,
                )
            )
        else:
            lx, ly, lz = p.center
            out.append(
                Sphere(
                    (_r3(x + c * lx - s * ly), _r3(y + s * lx + c * ly), _r3(lz)),
                    _r3(p.radius),
                    p.material,
                    p.kind,
                )
            )
    return out


class _Builder:
    """Collects primitives and people, then makes the :class:`World`."""

    def __init__(self) -> None:
        self.boxes: list[Box] = []
        self.cylinders: list[Cylinder] = []
        self.spheres: list[Sphere] = []
        self.humans: list[Human] = []

    def add(self, prims: Sequence[Prim]) -> None:
        for p in prims:
            if isinstance(p, Box):
                self.boxes.append(p)
            elif isinstance(p, Cylinder):
                self.cylinders.append(p)
            else:
                self.spheres.append(p)

    def put(self, obj: _Object, x: float, y: float, yaw_deg: float) -> None:
        self.add(_place(obj, x, y, yaw_deg))

    def wall(
        self, a: tuple[float, float], b: tuple[float, float], height: float, mat: Material, t: float = _WALL_T
    ) -> None:
        """A wall box whose centre line runs from ``a`` to ``b``."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        yaw = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
        self.put(
            _Object(
                (Box((0.0, 0.0, height / 2.0), (length, t, height), 0.0, mat, "wall"),), length / 2, t / 2
            ),
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            yaw,
        )

    def paneled_wall(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        height: float,
        mats: Sequence[Material],
        look: _Look,
        panel_m: float,
        t: float = _WALL_T,
    ) -> None:
        """A wall from ``a`` to ``b`` made of panels about ``panel_m`` long, each with one of ``mats``."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        n = max(1, round(length / panel_m)) if panel_m > 0 else 1
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        for i in range(n):
            s0 = length * i / n - (_OVERLAP if i > 0 else 0.0)
            s1 = length * (i + 1) / n + (_OVERLAP if i < n - 1 else 0.0)
            mat = mats[0] if len(mats) == 1 or look.rng.chance(0.7) else look.rng.choice(mats[1:])
            self.wall((a[0] + ux * s0, a[1] + uy * s0), (a[0] + ux * s1, a[1] + uy * s1), height, mat, t)

    def enclosure(
        self, x0: float, x1: float, y0: float, y1: float, height: float, look: _Look, panel_m: float
    ) -> None:
        """Four walls whose inner faces are the rectangle's sides."""
        mats = [look.wall(), look.wall()]
        h = _WALL_T / 2.0
        self.paneled_wall((x0 - _WALL_T, y0 - h), (x1 + _WALL_T, y0 - h), height, mats, look, panel_m)
        self.paneled_wall((x1 + _WALL_T, y1 + h), (x0 - _WALL_T, y1 + h), height, mats, look, panel_m)
        self.paneled_wall((x0 - h, y1), (x0 - h, y0), height, mats, look, panel_m)
        self.paneled_wall((x1 + h, y0), (x1 + h, y1), height, mats, look, panel_m)

    def world(self, **kwargs: object) -> World:
        return World(
            boxes=tuple(self.boxes),
            cylinders=tuple(self.cylinders),
            spheres=tuple(self.spheres),
            humans=tuple(self.humans),
            **kwargs,  # type: ignore[arg-type]
        )


# ---- obstacle templates ----------------------------------------------------------------------
# Each makes one obstacle in its own frame; ``k`` scales its size; ``top`` is the ceiling height.

Template = Callable[[Rng, _Look, float, float], _Object]


def _crate_stack(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    n = rng.integer(1, 3)
    sx, sy = rng.uniform(0.5, 1.2) * k, rng.uniform(0.5, 1.2) * k
    z = 0.0
    prims: list[Prim] = []
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE, Texture.STRIPES))
    for i in range(n):
        h = rng.uniform(0.4, 0.9) if i < n - 1 else rng.uniform(0.5, 1.1)
        f = 1.0 if i == 0 else rng.uniform(0.6, 0.8) ** i
        yaw = 0.0 if i == 0 else rng.uniform(-15.0, 15.0)
        prims.append(Box((0.0, 0.0, z + h / 2), (sx * f, sy * f, h), yaw, mat, "crate"))
        z += h
        if rng.chance(0.35):
            mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    return _Object(tuple(prims), sx / 2, sy / 2)


def _cabinet(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    sx, sy, sz = rng.uniform(0.6, 1.5) * k, rng.uniform(0.4, 0.7) * k, min(top - 0.1, rng.uniform(1.4, 2.2))
    return _Object((Box((0.0, 0.0, sz / 2), (sx, sy, sz), 0.0, look.material(), "cabinet"),), sx / 2, sy / 2)


def _pillar(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    s = rng.uniform(0.3, 0.7) * k
    sy = s * rng.uniform(0.7, 1.3)
    return _Object((Box((0.0, 0.0, top / 2), (s, sy, top), 0.0, look.wall(), "pillar"),), s / 2, sy / 2)


def _pole(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    r = rng.uniform(0.05, 0.15) * k
    return _Object((Cylinder((0.0, 0.0), r, 0.0, top, look.material(), "pole"),), r, r)


def _column(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    r = rng.uniform(0.25, 0.5) * k
    h = top if rng.chance(0.4) else rng.uniform(1.0, 1.8)
    return _Object((Cylinder((0.0, 0.0), r, 0.0, h, look.material(), "column"),), r, r)


def _plant(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    r = rng.uniform(0.18, 0.3) * k
    h = rng.uniform(0.35, 0.6)
    leaves = rng.uniform(0.3, 0.5) * k
    pot = Cylinder((0.0, 0.0), r, 0.0, h, look.material(), "pot")
    green = Material(look.color(((0.15, 0.4, 0.12), (0.25, 0.5, 0.2))), look.texture((Texture.NOISE,)), 0.1)
    bush = Sphere((0.0, 0.0, h + leaves * 0.8), leaves, green, "plant")
    return _Object((pot, bush), max(r, leaves), max(r, leaves))


def _table(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    sx, sy = rng.uniform(1.0, 1.8) * k, rng.uniform(0.6, 1.0) * k
    z = rng.uniform(0.95, 1.1)
    th = 0.05
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    leg = look.material()
    prims: list[Prim] = [Box((0.0, 0.0, z - th / 2), (sx, sy, th), 0.0, mat, "table")]
    for ax in (-1, 1):
        for ay in (-1, 1):
            prims.append(
                Box(
                    (ax * (sx / 2 - 0.06), ay * (sy / 2 - 0.06), (z - th) / 2),
                    (0.05, 0.05, z - th),
                    0.0,
                    leg,
                    "table_leg",
                )
            )
    return _Object(tuple(prims), sx / 2, sy / 2)


def _high_table(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    r = rng.uniform(0.35, 0.55) * k
    z = rng.uniform(1.05, 1.15)
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.TILES))
    metal = look.material()
    return _Object(
        (
            Cylinder((0.0, 0.0), r, z - 0.04, z, mat, "high_table"),
            Cylinder((0.0, 0.0), 0.04, 0.03, z - 0.04, metal, "table_leg"),
            Cylinder((0.0, 0.0), 0.25, 0.0, 0.03, metal, "table_leg"),
        ),
        r,
        r,
    )


def _signboard(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    w = rng.uniform(1.0, 2.0) * k
    h = rng.uniform(0.5, 0.8)
    board = look.material(textures=(Texture.PLAIN, Texture.STRIPES, Texture.CHECKER, Texture.NOISE))
    post = look.material()
    if rng.chance(0.5):  # standing, on two posts
        z0 = rng.uniform(1.0, 1.35)
        z1 = z0 + h
        parts: list[Prim] = [Box((0.0, 0.0, (z0 + z1) / 2), (w, 0.04, h), 0.0, board, "signboard")]
        parts += [Cylinder((ax * (w / 2 - 0.05), 0.0), 0.03, 0.0, z1, post, "sign_post") for ax in (-1, 1)]
    else:  # hanging from the ceiling
        z0 = rng.uniform(1.3, 1.45)
        z1 = min(z0 + h, top - 0.3)
        parts = [Box((0.0, 0.0, (z0 + z1) / 2), (w, 0.04, z1 - z0), 0.0, board, "signboard")]
        parts += [Cylinder((ax * (w / 2 - 0.1), 0.0), 0.01, z1, top, post, "sign_post") for ax in (-1, 1)]
    return _Object(tuple(parts), w / 2, 0.1)


def _shelf(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    w = rng.uniform(1.2, 2.4) * k
    d = rng.uniform(0.35, 0.5)
    h = min(top - 0.2, rng.uniform(1.8, 2.2))
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    levels = [0.1, rng.uniform(0.5, 0.75), rng.uniform(1.1, 1.35), h - 0.015]
    prims: list[Prim] = [
        Box((ax * (w / 2 - 0.02), 0.0, h / 2), (0.04, d, h), 0.0, mat, "shelf_side") for ax in (-1, 1)
    ]
    prims += [Box((0.0, 0.0, z), (w - 0.08, d, 0.03), 0.0, mat, "shelf") for z in levels]
    if rng.chance(0.4):
        prims.append(
            Box((0.0, -d / 2 + 0.01, h / 2), (w - 0.08, 0.02, h), 0.0, look.material(), "shelf_side")
        )
    return _Object(tuple(prims), w / 2, d / 2)


def _fan(rng: Rng, look: _Look, top: float, k: float) -> _Object:
    r = rng.uniform(0.5, 0.8) * k
    z0 = rng.uniform(1.35, 1.45)
    blade = look.material(textures=(Texture.PLAIN, Texture.WOOD, Texture.STRIPES))
    metal = look.material()
    return _Object(
        (
            Cylinder((0.0, 0.0), r, z0, z0 + 0.06, blade, "fan"),
            Cylinder((0.0, 0.0), 0.12, z0 + 0.06, z0 + 0.2, metal, "fan_motor"),
            Cylinder((0.0, 0.0), 0.025, z0 + 0.2, top, metal, "fan_rod"),
        ),
        r,
        r,
    )


VERTICAL_TEMPLATES: dict[str, tuple[Template, float]] = {
    "crate": (_crate_stack, 3.0),
    "cabinet": (_cabinet, 2.0),
    "pillar": (_pillar, 1.5),
    "pole": (_pole, 1.0),
    "column": (_column, 1.5),
    "plant": (_plant, 1.0),
}
"""Vertical obstacles of :func:`room` and their weights."""
HORIZONTAL_TEMPLATES: dict[str, tuple[Template, float]] = {
    "table": (_table, 2.0),
    "high_table": (_high_table, 1.5),
    "signboard": (_signboard, 1.5),
    "shelf": (_shelf, 1.5),
    "fan": (_fan, 1.0),
}
"""Horizontal structures of :func:`room` and their weights."""


# ---- clearance -------------------------------------------------------------------------------


def clearance_rows(rows: FloatArray, points: npt.ArrayLike) -> FloatArray:
    """Distance from each point (N, 3) to the nearest compiled primitive in ``rows`` (negative inside)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if rows.shape[0] == 0:
        return np.full(p.shape[0], np.inf)
    d = p[:, None, :] - rows[None, :, C_CENTER : C_CENTER + 3]  # (N, M, 3)
    c, s = rows[:, C_COS], rows[:, C_SIN]
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    lz = d[..., 2]
    half = rows[:, C_HALF : C_HALF + 3]
    q = np.stack([np.abs(lx), np.abs(ly), np.abs(lz)], axis=-1) - half  # (N, M, 3)
    box = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    qr = np.hypot(lx, ly) - half[:, 0]
    qz = np.abs(lz) - half[:, 2]
    cyl = np.hypot(np.maximum(qr, 0.0), np.maximum(qz, 0.0)) + np.minimum(np.maximum(qr, qz), 0.0)
    sph = np.sqrt(lx * lx + ly * ly + lz * lz) - half[:, 0]
    kind = rows[:, C_TYPE]
    dist = np.where(kind == PrimType.BOX, box, np.where(kind == PrimType.CYLINDER, cyl, sph))
    out: FloatArray = dist.min(axis=1)
    return out


def world_rows(world: World, include_humans: bool = True) -> FloatArray:
    """Compiled static primitives, plus every person standing at their start when ``include_humans``."""
    boxes, cyls, sphs = list(world.boxes), list(world.cylinders), list(world.spheres)
    if include_humans:
        for h in world.humans:
            body, head = h.primitives_at(*h.start)
            cyls.append(body)
            sphs.append(head)
    return compile_primitives(boxes, cyls, sphs)


def clearance(world: World, points: npt.ArrayLike, include_humans: bool = True) -> FloatArray:
    """Distance from each point (N, 3) to the nearest obstacle surface (floor and ceiling excluded)."""
    return clearance_rows(world_rows(world, include_humans), points)


def spawn_points(region: Region, n: int = 7, heights: Sequence[float] = (0.9, 1.2, 1.5)) -> FloatArray:
    """An ``n`` x ``n`` grid over the spawn region (corners included) at each height: (n * n * H, 3)."""
    xs = np.linspace(region.x[0], region.x[1], n)
    ys = np.linspace(region.y[0], region.y[1], n)
    gx, gy, gz = np.meshgrid(xs, ys, np.asarray(heights, dtype=np.float64), indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)


def spawn_clearance(world: World) -> float:
    """Smallest clearance over the spawn grid (people at their starts included)."""
    return float(clearance(world, spawn_points(world.spawn)).min())


def _check(world: World) -> World:
    gap = spawn_clearance(world)
    if gap < SPAWN_CLEARANCE_M - 1e-9:
        raise RuntimeError(f"generator bug: spawn region of {world.name!r} has only {gap:.3f} m clearance")
    return world


# ---- shared pieces ---------------------------------------------------------------------------


def _pick_template(rng: Rng, table: dict[str, tuple[Template, float]]) -> Template:
    return rng.weighted([(tpl, w) for tpl, w in table.values()])


def _scatter(
    b: _Builder,
    rng: Rng,
    look: _Look,
    objects: Sequence[_Object],
    area: tuple[float, float, float, float],
    keep_out: list[_Rect],
    gap: float,
    wall_gap: float,
    tries: int = 300,
) -> int:
    """Place objects at random (x, y, yaw) in ``area`` without overlap (``gap`` apart); returns how many."""
    x0, x1, y0, y1 = area
    placed = 0
    for obj in objects:
        for _ in range(tries):
            yaw = rng.uniform(-180.0, 180.0)
            rect = _Rect(rng.uniform(x0, x1), rng.uniform(y0, y1), obj.hx, obj.hy, math.radians(yaw))
            if any(
                not (x0 + wall_gap <= cx <= x1 - wall_gap and y0 + wall_gap <= cy <= y1 - wall_gap)
                for cx, cy in rect.corners()
            ):
                continue
            if any(rect.overlaps(o, gap) for o in keep_out):
                continue
            keep_out.append(rect)
            b.put(obj, rect.x, rect.y, yaw)
            placed += 1
            break
    return placed


def _spawn_rect(
    rng: Rng, area: tuple[float, float, float, float], size: tuple[float, float], central: float
) -> Region:
    """A spawn region of ``size`` inside the middle ``central`` fraction of ``area``."""
    x0, x1, y0, y1 = area
    if min(x1 - x0 - size[0], y1 - y0 - size[1]) < 2 * SPAWN_CLEARANCE_M + 0.2:
        raise ValueError(
            f"the floor ({x1 - x0:.2f} x {y1 - y0:.2f} m) is too small for a {size[0]} x {size[1]} m "
            f"spawn region with {SPAWN_CLEARANCE_M} m clearance"
        )
    cx = (x0 + x1) / 2 + rng.uniform(-0.5, 0.5) * central * max(
        0.0, (x1 - x0) - size[0] - 2 * SPAWN_CLEARANCE_M - 0.4
    )
    cy = (y0 + y1) / 2 + rng.uniform(-0.5, 0.5) * central * max(
        0.0, (y1 - y0) - size[1] - 2 * SPAWN_CLEARANCE_M - 0.4
    )
    return Region(
        (_r3(cx - size[0] / 2), _r3(cx + size[0] / 2)), (_r3(cy - size[1] / 2), _r3(cy + size[1] / 2))
    )


def _region_rect(region: Region, margin: float) -> _Rect:
    return _Rect(
        (region.x[0] + region.x[1]) / 2,
        (region.y[0] + region.y[1]) / 2,
        (region.x[1] - region.x[0]) / 2 + margin,
        (region.y[1] - region.y[0]) / 2 + margin,
        0.0,
    )


def _ceiling(rng: Rng, ceiling: Span) -> float:
    z = round(rng.span(ceiling), 2)
    if not 2.0 <= z <= 6.0:
        raise ValueError(f"ceiling must be within 2..6 m, got {z}")
    return z


def _size(rng: Rng, size: tuple[float, float], jitter: float) -> tuple[float, float]:
    if size[0] <= 0 or size[1] <= 0:
        raise ValueError(f"size must be positive, got {size}")
    return (
        round(size[0] * rng.uniform(1 - jitter, 1 + jitter), 2),
        round(size[1] * rng.uniform(1 - jitter, 1 + jitter), 2),
    )


def _finish(
    b: _Builder, look: _Look, lighting: str, *, generator: str, seed: int, description: str, **kw: object
) -> World:
    world = b.world(
        name=f"{generator}-{seed}",
        generator=generator,
        seed=seed,
        description=description,
        floor=look.plane(_FLOORS),
        ceiling=look.plane(_CEILINGS),
        lighting=look.lighting(lighting),
        **kw,
    )
    return _check(world)


def _texture_note(texture_set: str) -> str:
    return "" if texture_set == "default" else f"; {texture_set} textures"


# ---- generators ------------------------------------------------------------------------------


def room(
    seed: int,
    *,
    size: tuple[float, float] = (24.0, 20.0),
    size_jitter: float = 0.1,
    density: float = 6.0,
    horizontal_fraction: float = 0.35,
    min_horizontal: int = 3,
    obstacle_scale: float = 1.0,
    min_gap: float = 1.0,
    spawn_size: tuple[float, float] = (2.0, 2.0),
    ceiling: Span = (2.8, 3.5),
    wall_panel_m: float = 4.0,
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """An enclosed area with scattered static obstacles of varied size and shape.

    Args:
        seed: layout and appearance seed.
        size: (x, y) inner floor size (m), each scaled by ``1 +- size_jitter``.
        size_jitter: relative random change of each side.
        density: obstacles per 100 m^2 of floor (before rejection: a crowded room may get fewer).
        horizontal_fraction: share of obstacles that are horizontal structures (tables, high tables,
            signboards, shelves, ceiling fans) cutting through the flight band.
        min_horizontal: at least this many horizontal structures.
        obstacle_scale: multiplies obstacle footprints.
        min_gap: smallest gap between obstacles, and between obstacles and walls (m).
        spawn_size: (x, y) size of the spawn region, placed near the middle and kept clear.
        ceiling: ceiling height (m) or range.
        wall_panel_m: walls are split into panels about this long, with two alternating materials.
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    if density < 0 or not 0.0 <= horizontal_fraction <= 1.0 or min_horizontal < 0 or min_gap < 0:
        raise ValueError(
            "room: density, min_horizontal and min_gap must be >= 0 and horizontal_fraction in 0..1"
        )
    top = _ceiling(rng, ceiling)
    w, d = _size(rng, size, size_jitter)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = _Builder()
    b.enclosure(*area, top, look, wall_panel_m)
    spawn = _spawn_rect(rng, area, spawn_size, 0.5)
    n = round(density * w * d / 100.0)
    n_h = min(n, max(min_horizontal, round(n * horizontal_fraction)))
    kinds = [True] * n_h + [False] * (n - n_h)
    rng.shuffle(kinds)
    objects = [
        _pick_template(rng, HORIZONTAL_TEMPLATES if h else VERTICAL_TEMPLATES)(rng, look, top, obstacle_scale)
        for h in kinds
    ]
    keep_out = [_region_rect(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - min_gap))]
    placed = _scatter(b, rng, look, objects, area, keep_out, min_gap, min_gap)
    return _finish(
        b,
        look,
        lighting,
        generator="room",
        seed=seed,
        description=f"room {w} x {d} m, {placed} obstacles, ceiling {top} m{_texture_note(texture_set)}",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )


def poles(
    seed: int,
    *,
    size: tuple[float, float] = (14.0, 12.0),
    size_jitter: float = 0.08,
    density: float = 12.0,
    radius: tuple[float, float] = (0.05, 0.25),
    square_fraction: float = 0.15,
    min_gap: float = 1.0,
    spawn_size: tuple[float, float] = (1.6, 1.6),
    ceiling: Span = (2.8, 3.5),
    wall_panel_m: float = 2.5,
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """A small enclosed area with poles (floor to ceiling, with a base collar) and a few square pillars.

    Args:
        seed: layout and appearance seed.
        size: (x, y) inner floor size (m), each scaled by ``1 +- size_jitter``.
        size_jitter: relative random change of each side.
        density: poles per 100 m^2 of floor.
        radius: pole radius range (m).
        square_fraction: share of square pillars instead of round poles.
        min_gap: smallest gap between poles and from the walls (m).
        spawn_size: (x, y) size of the spawn region.
        ceiling: ceiling height (m) or range.
        wall_panel_m: wall panel length (m).
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    if density < 0 or radius[0] <= 0 or radius[1] < radius[0] or min_gap < 0:
        raise ValueError("poles: density and min_gap must be >= 0 and 0 < radius[0] <= radius[1]")
    top = _ceiling(rng, ceiling)
    w, d = _size(rng, size, size_jitter)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = _Builder()
    b.enclosure(*area, top, look, wall_panel_m)
    spawn = _spawn_rect(rng, area, spawn_size, 0.6)
    pole_mat = look.material()
    objects = []
    for _ in range(round(density * w * d / 100.0)):
        r = rng.uniform(*radius)
        mat = pole_mat if rng.chance(0.6) else look.material()
        if rng.chance(square_fraction):
            s = 2 * r + 0.1
            objects.append(
                _Object((Box((0.0, 0.0, top / 2), (s, s, top), 0.0, mat, "pillar"),), s / 2, s / 2)
            )
        else:
            collar = Cylinder((0.0, 0.0), r + 0.06, 0.0, 0.12, look.material(), "pole_base")
            objects.append(
                _Object((Cylinder((0.0, 0.0), r, 0.0, top, mat, "pole"), collar), r + 0.06, r + 0.06)
            )
    keep_out = [_region_rect(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - min_gap))]
    placed = _scatter(b, rng, look, objects, area, keep_out, min_gap, min_gap)
    return _finish(
        b,
        look,
        lighting,
        generator="poles",
        seed=seed,
        description=f"enclosed area {w} x {d} m with {placed} poles, ceiling {top} m"
        f"{_texture_note(texture_set)}",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )


def hallway(
    seed: int,
    *,
    length: Span = (30.0, 45.0),
    width: Span = (4.0, 6.0),
    n_obstacles: int = 0,
    pillar_spacing: float = 0.0,
    min_passage: float = 1.4,
    wall_panel_m: float = 4.0,
    spawn_yaw_spread_deg: float = 30.0,
    ceiling: Span = (2.8, 3.5),
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """A straight hallway along +x, closed at both ends; the spawn is near the west end facing east.

    Args:
        seed: layout and appearance seed.
        length: inner length (m) or range.
        width: inner width (m) or range; at least 2.2 m so the spawn keeps its clearance.
        n_obstacles: obstacles set against the walls (crates, cabinets, shelves, tables, signboards,
            plants), leaving at least ``min_passage`` free across.
        pillar_spacing: pilasters along both walls every this many metres (0: none).
        min_passage: free width kept beside every obstacle (m).
        wall_panel_m: wall panel length (m).
        spawn_yaw_spread_deg: the spawn yaw is 0 +- this.
        ceiling: ceiling height (m) or range.
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    top = _ceiling(rng, ceiling)
    length_m, width_m = round(rng.span(length), 2), round(rng.span(width), 2)
    if width_m < 2 * SPAWN_CLEARANCE_M + 0.2 or length_m < 8.0:
        raise ValueError(f"hallway: width must be >= 2.2 m and length >= 8 m, got {width_m} and {length_m}")
    if n_obstacles < 0 or pillar_spacing < 0 or min_passage <= 0:
        raise ValueError("hallway: n_obstacles and pillar_spacing must be >= 0, min_passage > 0")
    hw = width_m / 2
    b = _Builder()
    b.enclosure(0.0, length_m, -hw, hw, top, look, wall_panel_m)
    sx1 = 3.0
    spawn = Region((1.2, sx1), (_r3(-(hw - SPAWN_CLEARANCE_M - 0.05)), _r3(hw - SPAWN_CLEARANCE_M - 0.05)))
    free_from = sx1 + SPAWN_CLEARANCE_M + 0.5
    keep_out: list[_Rect] = []
    if pillar_spacing > 0:
        pil_mat = look.wall()
        depth, wide = rng.uniform(0.15, 0.25), rng.uniform(0.3, 0.5)
        x = pillar_spacing / 2 + rng.uniform(0.0, pillar_spacing / 2)
        while x < length_m - 0.5:
            if x > free_from:
                for side in (-1, 1):
                    obj = _Object(
                        (Box((0.0, 0.0, top / 2), (wide, depth + 0.05, top), 0.0, pil_mat, "pillar"),),
                        wide / 2,
                        depth / 2,
                    )
                    y = side * (hw - depth / 2 + 0.025)
                    b.put(obj, x, y, 0.0)
                    keep_out.append(_Rect(x, y, wide / 2, depth / 2, 0.0))
            x += pillar_spacing
    wall_kinds: dict[str, tuple[Template, float]] = {
        "crate": (_crate_stack, 2.0),
        "cabinet": (_cabinet, 2.0),
        "shelf": (_shelf, 1.5),
        "table": (_table, 1.0),
        "signboard": (_signboard, 1.0),
        "plant": (_plant, 1.0),
    }
    placed = 0
    for _ in range(n_obstacles):
        obj = _pick_template(rng, wall_kinds)(rng, look, top, 1.0)
        if width_m - 2 * obj.hy - 0.3 < min_passage:  # too deep for this hallway: leave it out
            continue
        for _try in range(100):
            side = rng.choice((-1, 1))
            x = rng.uniform(free_from + obj.hx, length_m - obj.hx - 0.05)
            y = side * (hw - obj.hy - 0.03)
            rect = _Rect(x, y, obj.hx, obj.hy, 0.0)
            if any(rect.overlaps(o, 1.0) for o in keep_out):
                continue
            keep_out.append(rect)
            b.put(obj, x, y, 0.0 if side < 0 else 180.0)
            placed += 1
            break
    spread = math.radians(spawn_yaw_spread_deg)
    return _finish(
        b,
        look,
        lighting,
        generator="hallway",
        seed=seed,
        description=f"straight hallway {length_m} x {width_m} m, {placed} obstacles, ceiling {top} m"
        f"{_texture_note(texture_set)}",
        spawn=Region(spawn.x, spawn.y, (-spread, spread)),
        ceiling_z=top,
    )


def turns_hallway(
    seed: int,
    *,
    width: float = 3.0,
    lengths: tuple[float, float, float] = (12.0, 8.0, 10.0),
    turns: tuple[str, str] = ("left", "right"),
    goal_distance: float = 5.0,
    goal_radius: float = 0.75,
    spawn_yaw_spread_deg: float = 5.0,
    wall_panel_m: float = 4.0,
    ceiling: Span = 3.0,
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """The energy hallway: three straight segments joined by two 45-degree turns, a goal after the second.

    The first segment starts at the origin along +x; the spawn region is 1.2-2.0 m into it, facing
    along it; the goal is ``goal_distance`` m into the third segment, on its centre line.

    Args:
        seed: appearance seed (the geometry follows from the other parameters).
        width: inner width (m), >= 2.2.
        lengths: centre-line lengths of the three segments (m).
        turns: direction of each turn, ``left`` or ``right``.
        goal_distance: distance of the goal past the second turn (m), less than the third length - 1.
        goal_radius: goal radius (m).
        spawn_yaw_spread_deg: the spawn yaw is 0 +- this.
        wall_panel_m: wall panel length (m).
        ceiling: ceiling height (m) or range.
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    if width < 2 * SPAWN_CLEARANCE_M + 0.2 or min(lengths) < 4.0 or len(lengths) != 3:
        raise ValueError(
            f"turns_hallway: width must be >= 2.2 m and 3 lengths >= 4 m, got {width}, {lengths}"
        )
    if not 0.0 < goal_distance < lengths[2] - 1.0:
        raise ValueError(
            f"turns_hallway: goal_distance must be in (0, {lengths[2] - 1.0}), got {goal_distance}"
        )
    signs = []
    for turn in turns:
        if turn not in ("left", "right"):
            raise ValueError(f"turns_hallway: turns must be 'left' or 'right', got {turn!r}")
        signs.append(1.0 if turn == "left" else -1.0)
    top = _ceiling(rng, ceiling)
    headings = [0.0, signs[0] * math.pi / 4, (signs[0] + signs[1]) * math.pi / 4]
    pts = [(0.0, 0.0)]
    for L, h in zip(lengths, headings, strict=True):
        pts.append((pts[-1][0] + L * math.cos(h), pts[-1][1] + L * math.sin(h)))
    b = _Builder()
    mats = [look.wall(), look.wall()]
    t = _WALL_T
    half = width / 2 + t / 2
    for side in (1.0, -1.0):
        normals = [(-math.sin(h) * side, math.cos(h) * side) for h in headings]
        ends = [(pts[0][0] + half * normals[0][0], pts[0][1] + half * normals[0][1])]
        for k in (1, 2):
            n1, n2 = normals[k - 1], normals[k]
            f = half / (1.0 + n1[0] * n2[0] + n1[1] * n2[1])
            ends.append((pts[k][0] + f * (n1[0] + n2[0]), pts[k][1] + f * (n1[1] + n2[1])))
        ends.append((pts[3][0] + half * normals[2][0], pts[3][1] + half * normals[2][1]))
        for k in range(3):
            b.paneled_wall(ends[k], ends[k + 1], top, mats, look, wall_panel_m)
        for k in (1, 2):  # fill the joint; on the inside of a turn the notch reaches a little farther
            inner = signs[k - 1] * side > 0
            r = (t / 2) / math.cos(math.pi / 8) if inner else t / 2
            b.add([Cylinder((_r3(ends[k][0]), _r3(ends[k][1])), _r3(r + 0.002), 0.0, top, mats[0], "wall")])
    for k, h in ((0, headings[0] + math.pi), (3, headings[2])):  # end walls
        ux, uy = math.cos(h), math.sin(h)
        cx, cy = pts[k][0] + ux * t / 2, pts[k][1] + uy * t / 2
        nx, ny = -uy, ux
        e = width / 2 + t
        b.wall((cx - nx * e, cy - ny * e), (cx + nx * e, cy + ny * e), top, mats[0])
    c3, s3 = math.cos(headings[2]), math.sin(headings[2])
    goal = Goal(_r3(pts[2][0] + goal_distance * c3), _r3(pts[2][1] + goal_distance * s3), goal_radius)
    spread = math.radians(spawn_yaw_spread_deg)
    y_half = _r3(min(0.3, width / 2 - SPAWN_CLEARANCE_M - 0.05))
    return _finish(
        b,
        look,
        lighting,
        generator="turns_hallway",
        seed=seed,
        description=f"energy hallway {width} m wide, segments {lengths[0]}/{lengths[1]}/{lengths[2]} m, "
        f"turns {turns[0]}/{turns[1]} 45 deg, goal {goal_distance} m past the second turn"
        f"{_texture_note(texture_set)}",
        spawn=Region((1.2, 2.0), (-y_half, y_half), (-spread, spread)),
        goal=goal,
        ceiling_z=top,
    )


def maze(
    seed: int,
    *,
    cells: tuple[int, int] = (9, 7),
    width: tuple[float, float] = (1.6, 2.5),
    wall_thickness: float = 0.15,
    straightness: float = 0.6,
    loops: float = 0.1,
    max_wall_cells: int = 1,
    plaza: int = 0,
    spawn_yaw_spread_deg: float = 5.0,
    ceiling: Span = (2.8, 3.5),
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """A maze of narrow pathways and no scattered obstacles.

    A grid of ``cells`` whose columns and rows have free widths drawn from ``width``; a random
    depth-first maze with a bias to go straight, plus ``loops`` x (number of cells) extra openings.
    The spawn is at the start of the longest straight pathway, facing along it (the row and column
    of the spawn cell are widened to 2.2 m so it keeps 1 m clearance).

    Args:
        seed: layout and appearance seed.
        cells: (columns, rows).
        width: free width range of a pathway (m).
        wall_thickness: inner wall thickness (m).
        straightness: probability of carrying on straight while carving (0..1): higher, longer corridors.
        loops: extra openings per cell (0: a perfect maze).
        max_wall_cells: wall boxes span at most this many cells (each with its own material).
        plaza: when >= 2, the inner walls of a ``plaza`` x ``plaza`` block of cells around the spawn
            cell are removed, giving an open hall to start in (0: none).
        spawn_yaw_spread_deg: the spawn yaw is the pathway direction +- this.
        ceiling: ceiling height (m) or range.
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    nx, ny = cells
    if nx < 2 or ny < 2 or not 0.0 < width[0] <= width[1] or not 0.0 <= straightness <= 1.0 or loops < 0:
        raise ValueError("maze: cells >= 2x2, 0 < width[0] <= width[1], straightness in 0..1, loops >= 0")
    top = _ceiling(rng, ceiling)
    # open_e[i][j]: passage between cell (i, j) and (i + 1, j); open_n[i][j]: between (i, j) and (i, j + 1)
    open_e = [[False] * ny for _ in range(nx - 1)]
    open_n = [[False] * (ny - 1) for _ in range(nx)]
    steps = ((1, 0), (0, 1), (-1, 0), (0, -1))

    def carve(i: int, j: int, di: int, dj: int) -> None:
        if di:
            open_e[min(i, i + di)][j] = True
        else:
            open_n[i][min(j, j + dj)] = True

    seen = [[False] * ny for _ in range(nx)]
    start = (rng.integer(0, nx - 1), rng.integer(0, ny - 1))
    stack: list[tuple[int, int, int]] = [(start[0], start[1], rng.integer(0, 3))]
    seen[start[0]][start[1]] = True
    while stack:
        i, j, last = stack[-1]
        options = [
            k
            for k, (di, dj) in enumerate(steps)
            if 0 <= i + di < nx and 0 <= j + dj < ny and not seen[i + di][j + dj]
        ]
        if not options:
            stack.pop()
            continue
        k = last if last in options and rng.chance(straightness) else rng.choice(options)
        di, dj = steps[k]
        carve(i, j, di, dj)
        seen[i + di][j + dj] = True
        stack.append((i + di, j + dj, k))
    closed = [(i, j, 1, 0) for i in range(nx - 1) for j in range(ny) if not open_e[i][j]]
    closed += [(i, j, 0, 1) for i in range(nx) for j in range(ny - 1) if not open_n[i][j]]
    rng.shuffle(closed)
    for i, j, di, dj in closed[: round(loops * nx * ny)]:
        carve(i, j, di, dj)

    def is_open(i: int, j: int, di: int, dj: int) -> bool:
        ii, jj = i + di, j + dj
        if not (0 <= ii < nx and 0 <= jj < ny):
            return False
        return open_e[min(i, ii)][j] if di else open_n[i][min(j, jj)]

    wt = wall_thickness
    col_w = [round(rng.uniform(*width), 2) for _ in range(nx)]
    row_w = [round(rng.uniform(*width), 2) for _ in range(ny)]
    # the longest straight run (by cells) that starts against a wall
    best = (0, 0, 0, 0)  # (length, i, j, k)
    for i in range(nx):
        for j in range(ny):
            for k, (di, dj) in enumerate(steps):
                if is_open(i, j, -di, -dj):
                    continue
                n, ci, cj = 1, i, j
                while is_open(ci, cj, di, dj):
                    ci, cj, n = ci + di, cj + dj, n + 1
                if n > best[0]:
                    best = (n, i, j, k)
    _, si, sj, sk = best
    if plaza >= 2:
        p = min(plaza, nx, ny)
        i0, j0 = min(max(si - p // 2, 0), nx - p), min(max(sj - p // 2, 0), ny - p)
        for i in range(i0, i0 + p):
            for j in range(j0, j0 + p):
                if i + 1 < i0 + p:
                    open_e[i][j] = True
                if j + 1 < j0 + p:
                    open_n[i][j] = True
    wide = 2 * (SPAWN_CLEARANCE_M + 0.05) + 0.01
    col_w[si] = max(col_w[si], wide)
    row_w[sj] = max(row_w[sj], wide)
    xs = [0.0]
    for cw in col_w:
        xs.append(round(xs[-1] + cw + wt, 3))
    ys = [0.0]
    for rw in row_w:
        ys.append(round(ys[-1] + rw + wt, 3))
    b = _Builder()
    mats = [look.wall() for _ in range(3)]

    def wall_run(segments: list[tuple[float, float]], fixed: float, horizontal: bool, t: float) -> None:
        # segments of grid lines, merged into runs of at most max_wall_cells
        run: list[tuple[float, float]] = []
        for seg in [*segments, None]:
            if seg is not None and run and abs(run[-1][1] - seg[0]) < 1e-9 and len(run) < max_wall_cells:
                run.append(seg)
                continue
            if run:
                a, c = run[0][0] - t / 2, run[-1][1] + t / 2
                mat = mats[0] if look.rng.chance(0.6) else look.rng.choice(mats[1:])
                if horizontal:
                    b.wall((a, fixed), (c, fixed), top, mat, t)
                else:
                    b.wall((fixed, a), (fixed, c), top, mat, t)
            run = [seg] if seg is not None else []

    for j in range(ny + 1):  # horizontal grid lines y = ys[j]
        segs = [(xs[i], xs[i + 1]) for i in range(nx) if j in (0, ny) or not open_n[i][j - 1]]
        t = _WALL_T if j in (0, ny) else wt
        wall_run(segs, ys[j] - (t - wt) / 2 * (1 if j == 0 else -1) if j in (0, ny) else ys[j], True, t)
    for i in range(nx + 1):  # vertical grid lines x = xs[i]
        segs = [(ys[j], ys[j + 1]) for j in range(ny) if i in (0, nx) or not open_e[i - 1][j]]
        t = _WALL_T if i in (0, nx) else wt
        wall_run(segs, xs[i] - (t - wt) / 2 * (1 if i == 0 else -1) if i in (0, nx) else xs[i], False, t)
    cx, cy = (xs[si] + xs[si + 1]) / 2, (ys[sj] + ys[sj + 1]) / 2
    yaw0 = (0.0, math.pi / 2, math.pi, -math.pi / 2)[sk]
    spread = math.radians(spawn_yaw_spread_deg)
    spawn = Region(
        (_r3(cx - 0.05), _r3(cx + 0.05)), (_r3(cy - 0.05), _r3(cy + 0.05)), (yaw0 - spread, yaw0 + spread)
    )
    hall = f", a {plaza} x {plaza}-cell hall at the spawn" if plaza >= 2 else ""
    return _finish(
        b,
        look,
        lighting,
        generator="maze",
        seed=seed,
        description=f"maze {nx} x {ny} cells ({xs[-1]} x {ys[-1]} m), pathways {min(col_w + row_w)}-"
        f"{max(col_w + row_w)} m, longest straight run {best[0]} cells"
        f"{hall}{_texture_note(texture_set)}",
        spawn=spawn,
        ceiling_z=top,
    )


def _chair(look: _Look, mat: Material) -> _Object:
    seat = Box((0.0, 0.0, 0.23), (0.42, 0.42, 0.46), 0.0, mat, "chair")
    back = Box((0.0, 0.19, 0.72), (0.42, 0.05, 0.52), 0.0, mat, "chair")
    return _Object((seat, back), 0.21, 0.21)


def _stool(look: _Look, mat: Material) -> _Object:
    return _Object(
        (
            Cylinder((0.0, 0.0), 0.18, 0.7, 0.75, mat, "stool"),
            Cylinder((0.0, 0.0), 0.03, 0.0, 0.7, mat, "stool"),
        ),
        0.18,
        0.18,
    )


def _table_group(rng: Rng, look: _Look, high_fraction: float) -> _Object:
    """A cafe table with its seats, as one object."""
    chair_mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    top_mat = look.material(textures=(Texture.WOOD, Texture.PLAIN))
    metal = look.material()
    prims: list[Prim] = []
    if rng.chance(high_fraction):  # round high table with stools
        r = rng.uniform(0.35, 0.5)
        z = rng.uniform(1.05, 1.12)
        prims += [
            Cylinder((0.0, 0.0), r, z - 0.04, z, top_mat, "high_table"),
            Cylinder((0.0, 0.0), 0.04, 0.03, z - 0.04, metal, "table_leg"),
            Cylinder((0.0, 0.0), 0.25, 0.0, 0.03, metal, "table_leg"),
        ]
        n = rng.integer(2, 3)
        for s in range(n):
            a = 2 * math.pi * s / n + rng.uniform(-0.3, 0.3)
            prims += _place(_stool(look, chair_mat), (r + 0.25) * math.cos(a), (r + 0.25) * math.sin(a), 0.0)
        ext = r + 0.45
        return _Object(tuple(prims), ext, ext)
    long = rng.chance(0.3)
    sx = rng.uniform(1.4, 1.8) if long else rng.uniform(0.7, 0.85)
    sy = rng.uniform(0.75, 0.9) if long else sx
    z = 0.75
    prims += [
        Box((0.0, 0.0, z - 0.02), (sx, sy, 0.04), 0.0, top_mat, "cafe_table"),
        Box((0.0, 0.0, (z - 0.04) / 2), (0.08, 0.08, z - 0.04), 0.0, metal, "table_leg"),
    ]
    seats: list[tuple[float, float, float]] = []  # (x, y, yaw of the chair's back direction)
    per_side = 2 if long else 1
    for side in (-1, 1):
        for c in range(per_side):
            x = (c - (per_side - 1) / 2) * sx / per_side if per_side > 1 else 0.0
            if rng.chance(0.8):
                seats.append((x, side * (sy / 2 + 0.18), 0.0 if side > 0 else 180.0))
    if not long:
        for side in (-1, 1):
            if rng.chance(0.5):
                seats.append((side * (sx / 2 + 0.18), 0.0, -90.0 if side > 0 else 90.0))
    for x, y, yaw in seats:
        prims += _place(_chair(look, chair_mat), x, y, yaw + rng.uniform(-12.0, 12.0))
    return _Object(tuple(prims), sx / 2 + 0.45, sy / 2 + 0.45)


def cafe(
    seed: int,
    *,
    size: tuple[float, float] = (14.0, 11.0),
    size_jitter: float = 0.08,
    n_humans: int = 3,
    n_tables: int = 9,
    high_table_fraction: float = 0.35,
    n_plants: int = 3,
    n_fans: int = 2,
    n_pillars: int = 2,
    min_gap: float = 0.9,
    human_speed: tuple[float, float] = (0.8, 1.4),
    spawn_size: tuple[float, float] = (1.6, 1.6),
    ceiling: Span = (2.8, 3.3),
    wall_panel_m: float = 3.0,
    texture_set: str = "default",
    lighting: str = "auto",
) -> World:
    """A cafe: a counter with a back shelf along one wall, tables with chair-like boxes, high tables with
    stools, plants, ceiling fans, pillars, a hanging menu board, and ``n_humans`` walking people.

    Args:
        seed: layout and appearance seed.
        size: (x, y) inner floor size (m), each scaled by ``1 +- size_jitter``.
        size_jitter: relative random change of each side.
        n_humans: walking people (random walk, not avoiding the drone); they start in free floor,
            away from the spawn region.
        n_tables: table groups (before rejection).
        high_table_fraction: share of round high tables (top at 1.05-1.12 m) with stools.
        n_plants: potted plants.
        n_fans: ceiling fans (disc at 1.35-1.45 m).
        n_pillars: square pillars, floor to ceiling.
        min_gap: aisle width kept between groups and walls (m).
        human_speed: walking speed range (m/s).
        spawn_size: (x, y) size of the spawn region.
        ceiling: ceiling height (m) or range.
        wall_panel_m: wall panel length (m).
        texture_set: ``default``, ``plain`` or ``shift``.
        lighting: ``auto``, ``default``, ``random`` or ``shift``.
    """
    rng, look = Rng(seed), _Look(seed, texture_set)
    if min(n_humans, n_tables, n_plants, n_fans, n_pillars) < 0 or min_gap < 0:
        raise ValueError("cafe: counts and min_gap must be >= 0")
    top = _ceiling(rng, ceiling)
    w, d = _size(rng, size, size_jitter)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = _Builder()
    b.enclosure(*area, top, look, wall_panel_m)
    keep_out: list[_Rect] = []
    # counter along the north wall, a back shelf against the wall behind it
    cl = round(w * rng.uniform(0.35, 0.55), 2)
    cx = rng.uniform(-w / 2 + cl / 2 + 1.2, w / 2 - cl / 2 - 1.2)
    cy = d / 2 - 1.0 - 0.3
    body = look.material(textures=(Texture.WOOD, Texture.BRICK, Texture.TILES, Texture.PLAIN))
    top_mat = look.material(textures=(Texture.PLAIN, Texture.NOISE, Texture.WOOD))
    counter = _Object(
        (
            Box((0.0, 0.0, 0.525), (cl, 0.6, 1.05), 0.0, body, "counter"),
            Box((0.0, -0.05, 1.07), (cl + 0.1, 0.75, 0.04), 0.0, top_mat, "counter"),
        ),
        cl / 2 + 0.05,
        0.375,
    )
    b.put(counter, cx, cy, 0.0)
    keep_out.append(_Rect(cx, d / 2 - 0.7, cl / 2 + 0.05, 0.7, 0.0))  # counter and the staff aisle behind it
    back = _shelf(rng, look, top, 1.0)
    b.put(back, cx, d / 2 - back.hy - 0.02, 180.0)
    menu_w = min(2.0, cl * 0.6)
    menu = _Object(
        (
            Box(
                (0.0, 0.0, 1.7),
                (menu_w, 0.04, 0.6),
                0.0,
                look.material(textures=(Texture.STRIPES, Texture.CHECKER)),
                "signboard",
            ),
            Cylinder((-menu_w / 2 + 0.1, 0.0), 0.01, 2.0, top, look.material(), "sign_post"),
            Cylinder((menu_w / 2 - 0.1, 0.0), 0.01, 2.0, top, look.material(), "sign_post"),
        ),
        menu_w / 2,
        0.02,
    )
    b.put(menu, cx, cy - 0.9, 0.0)
    spawn = _spawn_rect(rng, (area[0], area[1], area[2], area[3] - 2.5), spawn_size, 0.8)
    keep_out.append(_region_rect(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - min_gap)))
    objects = [_table_group(rng, look, high_table_fraction) for _ in range(n_tables)]
    pil_mat = look.wall()
    for _ in range(n_pillars):
        s = rng.uniform(0.4, 0.6)
        objects.append(
            _Object((Box((0.0, 0.0, top / 2), (s, s, top), 0.0, pil_mat, "pillar"),), s / 2, s / 2)
        )
    objects += [_plant(rng, look, top, 1.0) for _ in range(n_plants)]
    placed = _scatter(b, rng, look, objects, area, keep_out, min_gap, min_gap * 0.6)
    fans = [_fan(rng, look, top, 0.9) for _ in range(n_fans)]
    _scatter(b, rng, look, fans, area, [_region_rect(spawn, SPAWN_CLEARANCE_M + 0.05)], 0.5, 0.5)
    # people start on free floor, apart, away from the spawn region
    rows = world_rows(b.world(name="partial"), include_humans=False)
    spawn_zone = _region_rect(spawn, 1.5)
    starts: list[tuple[float, float]] = []
    for _ in range(n_humans):
        for _try in range(500):
            x, y = rng.uniform(area[0] + 0.4, area[1] - 0.4), rng.uniform(area[2] + 0.4, area[3] - 0.4)
            if spawn_zone.overlaps(_Rect(x, y, 0.3, 0.3, 0.0), 0.0):
                continue
            if any(math.hypot(x - a, y - c) < 1.2 for a, c in starts):
                continue
            if clearance_rows(rows, [(x, y, 1.0), (x, y, 0.4)]).min() < 0.55:
                continue
            starts.append((_r3(x), _r3(y)))
            break
        else:
            raise RuntimeError(f"cafe: no free floor for person {len(starts)} (seed {seed}); lower n_tables")
    for x, y in starts:
        clothes, skin = look.human()
        b.humans.append(
            Human(
                start=(x, y),
                speed_m_s=round(rng.uniform(*human_speed), 2),
                height_m=round(rng.uniform(1.6, 1.9), 2),
                body_radius_m=round(rng.uniform(0.18, 0.24), 2),
                head_radius_m=round(rng.uniform(0.1, 0.12), 2),
                material=clothes,
                skin=skin,
            )
        )
    return _finish(
        b,
        look,
        lighting,
        generator="cafe",
        seed=seed,
        description=f"cafe {w} x {d} m, counter, {placed} table groups, pillars and plants, "
        f"{n_humans} walking people, ceiling {top} m{_texture_note(texture_set)}",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )


# ---- registry --------------------------------------------------------------------------------

Generator = Callable[..., World]
GENERATORS: dict[str, Generator] = {
    "hallway": hallway,
    "turns_hallway": turns_hallway,
    "room": room,
    "maze": maze,
    "poles": poles,
    "cafe": cafe,
}
"""Every generator by name."""


def generator_parameters(name: str) -> tuple[str, ...]:
    """The keyword parameters of generator ``name``."""
    fn = _lookup(name)
    return tuple(p for p in inspect.signature(fn).parameters if p != "seed")


def _lookup(name: str) -> Generator:
    if name not in GENERATORS:
        raise ValueError(f"unknown generator {name!r}; known: {', '.join(GENERATORS)}")
    return GENERATORS[name]


def generate(name: str, seed: int, **params: object) -> World:
    """The world made by generator ``name`` from ``seed`` and ``params``.

    Raises:
        ValueError: unknown generator, unknown parameter (the message names it and lists the
            known ones), a negative seed or a parameter value out of range.
    """
    fn = _lookup(name)
    known = generator_parameters(name)
    for key in params:
        if key not in known:
            raise ValueError(f"generator {name!r} has no parameter {key!r}; parameters: {', '.join(known)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return fn(seed, **params)


def with_name(world: World, name: str) -> World:
    """The same world under another name."""
    return replace(world, name=name)
