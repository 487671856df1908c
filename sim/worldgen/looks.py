"""How a world looks: materials of walls, obstacles, people, floor and ceiling, and its lighting.

:class:`Look` draws them from their own random stream (``"look"``), apart from the layout's, so
changing ``texture_set`` or ``lighting`` keeps the layout. ``texture_set`` is ``"default"`` (textures
with ids < 100), ``"plain"`` (untextured) or ``"shift"`` (only :data:`sim.scene.SHIFT_TEXTURES`, for
every surface including people and the floor); ``lighting`` is ``"auto"`` (``"shift"`` with the
shift set, else ``"random"``), ``"default"`` (the :class:`sim.scene.Lighting` default), ``"random"``
(a light from above, near-white, ambient 0.28-0.45) or ``"shift"`` (coloured, dim, low-angle). No
world but a shift one uses shift textures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from sim.scene import SHIFT_TEXTURES, Lighting, Material, Texture
from sim.worldgen.rng import Rng, r3

TEXTURE_SETS = ("default", "plain", "shift")
"""Values of a layout's ``texture_set``."""
LIGHTINGS = ("auto", "default", "random", "shift")
"""Values of a layout's ``lighting``."""

_NORMAL_TEXTURES = tuple(t for t in Texture if t not in SHIFT_TEXTURES)
_SHIFT_TEXTURES = tuple(t for t in Texture if t in SHIFT_TEXTURES)
WALL_TEXTURES = (Texture.PLAIN, Texture.BRICK, Texture.NOISE, Texture.STRIPES, Texture.TILES)
"""What a wall's material draws its texture from, each equally likely (the default texture set)."""
WALL_PERIOD_RANGE_M = (0.3, 1.2)
"""A wall texture's period (m), drawn uniformly: a wall that fills the frame cannot show its distance
apart from this period (the depth evaluation's scale-ambiguity ceiling uses both)."""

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
FLOORS: tuple[tuple[tuple[float, float, float], Texture, float], ...] = (
    ((0.13, 0.13, 0.14), Texture.NOISE, 0.3),  # asphalt
    ((0.12, 0.38, 0.10), Texture.NOISE, 0.1),  # artificial turf
    ((0.50, 0.34, 0.18), Texture.WOOD, 0.8),  # parquet
    ((0.55, 0.55, 0.52), Texture.TILES, 0.6),  # tiles
    ((0.70, 0.70, 0.70), Texture.CHECKER, 1.0),  # chequered
    ((0.48, 0.47, 0.45), Texture.NOISE, 1.0),  # concrete
    ((0.35, 0.20, 0.22), Texture.STRIPES, 0.15),  # carpet
    ((0.45, 0.42, 0.40), Texture.TILES, 1.0),  # large tiles
)
"""Floorings from asphalt to artificial turf: (colour, texture, scale)."""
FLOOR_NAMES = ("asphalt", "turf", "parquet", "tiles", "checker", "concrete", "carpet", "large_tiles")
"""Names of the :data:`FLOORS` entries, in order (a catalog spec's ``floor`` picks one)."""


def floor_material(name: str, seed: int) -> Material:
    """Flooring ``name`` of the table, colour and scale jittered from ``seed`` as a drawn floor's are.

    The catalog uses it to make a world's floor a given entry, so the depth-training worlds cover
    every flooring of the table (24 random draws had missed the turf)."""
    if name not in FLOOR_NAMES:
        raise ValueError(f"unknown floor {name!r}; floors: {', '.join(FLOOR_NAMES)}")
    color, texture, scale = FLOORS[FLOOR_NAMES.index(name)]
    rng = Rng(seed, "floor")
    c = [min(1.0, max(0.0, v + rng.uniform(-0.04, 0.04))) for v in color]
    return Material((round(c[0], 3), round(c[1], 3), round(c[2], 3)), texture, round(scale * rng.uniform(0.8, 1.25), 2))


CEILINGS: tuple[tuple[tuple[float, float, float], Texture, float], ...] = (
    ((0.90, 0.90, 0.88), Texture.PLAIN, 1.0),
    ((0.85, 0.85, 0.82), Texture.TILES, 0.6),
    ((0.70, 0.70, 0.72), Texture.NOISE, 1.0),
    ((0.60, 0.50, 0.40), Texture.WOOD, 1.0),
)
"""Ceilings: (colour, texture, scale)."""
_SHIFT_LIGHT_COLORS: tuple[tuple[float, float, float], ...] = (
    (1.00, 0.55, 0.30),
    (0.45, 0.60, 1.00),
    (0.50, 1.00, 0.55),
    (1.00, 0.45, 0.80),
    (0.95, 0.85, 0.35),
)


class Look:
    """Materials and lighting of one world, drawn from the appearance stream."""

    def __init__(self, seed: int, texture_set: str) -> None:
        if texture_set not in TEXTURE_SETS:
            raise ValueError(f"texture_set must be one of {TEXTURE_SETS}, got {texture_set!r}")
        self.rng = Rng(seed, "look")
        self.texture_set = texture_set

    def texture(self, preferred: Sequence[Texture] = _NORMAL_TEXTURES) -> Texture:
        """A texture from ``preferred``, or what the texture set imposes instead."""
        if self.texture_set == "shift":
            return self.rng.choice(_SHIFT_TEXTURES)
        if self.texture_set == "plain":
            return Texture.PLAIN
        return self.rng.choice(preferred)

    def color(
        self, palette: Sequence[tuple[float, float, float]], jitter: float = 0.05
    ) -> tuple[float, float, float]:
        """A colour of ``palette``, each channel jittered by up to ``jitter``."""
        base = self.rng.choice(palette)
        c = [min(1.0, max(0.0, v + self.rng.uniform(-jitter, jitter))) for v in base]
        return (round(c[0], 3), round(c[1], 3), round(c[2], 3))

    def material(
        self,
        palette: Sequence[tuple[float, float, float]] = _OBJECT_COLORS,
        textures: Sequence[Texture] = _NORMAL_TEXTURES,
        scale: tuple[float, float] = (0.15, 0.8),
    ) -> Material:
        """An obstacle material: colour, texture and texture period (m) drawn from the given choices."""
        color = self.color(palette)
        return Material(color, self.texture(textures), round(self.rng.uniform(*scale), 2))

    def wall(self) -> Material:
        """A wall material (:data:`WALL_TEXTURES`, period in :data:`WALL_PERIOD_RANGE_M`)."""
        return self.material(_WALL_COLORS, WALL_TEXTURES, WALL_PERIOD_RANGE_M)

    def plane(self, table: Sequence[tuple[tuple[float, float, float], Texture, float]]) -> Material:
        """A floor or ceiling from ``table`` (:data:`FLOORS`, :data:`CEILINGS`), colour and scale jittered."""
        color, texture, scale = self.rng.choice(table)
        c = self.color((color,), 0.04)
        if self.texture_set == "shift":
            texture = self.rng.choice(_SHIFT_TEXTURES)
        elif self.texture_set == "plain":
            texture = Texture.PLAIN
        return Material(c, texture, round(scale * self.rng.uniform(0.8, 1.25), 2))

    def human(self) -> tuple[Material, Material]:
        """A person's clothes and skin."""
        clothes = self.material(
            _CLOTHES_COLORS, (Texture.STRIPES, Texture.PLAIN, Texture.CHECKER, Texture.NOISE)
        )
        clothes = replace(clothes, scale_m=round(self.rng.uniform(0.08, 0.25), 2))
        skin_tex = self.rng.choice(_SHIFT_TEXTURES) if self.texture_set == "shift" else Texture.PLAIN
        skin = Material(self.color(_SKIN_COLORS, 0.03), skin_tex, 0.5)
        return clothes, skin

    def lighting(self, mode: str) -> Lighting:
        """The world's light for ``mode`` (one of :data:`LIGHTINGS`)."""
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
            r3(math.cos(el) * math.cos(az)),
            r3(math.cos(el) * math.sin(az)),
            r3(math.sin(el)),
        )
        return Lighting(direction, ambient, color)
