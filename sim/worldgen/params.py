"""Every layout's parameters: one frozen dataclass per layout, what several layouts share declared once.

:func:`sim.worldgen.registry.generate` turns a catalog spec's keyword parameters into one of these,
so an unknown name, or a value out of range on its own, fails before anything is drawn; a layout
checks what depends on its draws (a drawn width, a floor too small for its spawn region). A subclass
that repeats a shared field only changes its default. Size-like parameters accept a number or a
``(low, high)`` range sampled from the seed (:data:`~sim.worldgen.rng.Span`).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim.worldgen.clearance import SPAWN_CLEARANCE_M
from sim.worldgen.rng import Rng, Span


@dataclass(frozen=True, kw_only=True)
class LayoutParams:
    """What every layout takes: the ceiling and the look."""

    ceiling: Span = (2.8, 3.5)
    """Ceiling height (m) or range, within 2..6 m."""
    texture_set: str = "default"
    """``default``, ``plain`` or ``shift`` (:data:`sim.worldgen.looks.TEXTURE_SETS`)."""
    lighting: str = "auto"
    """``auto``, ``default``, ``random`` or ``shift`` (:data:`sim.worldgen.looks.LIGHTINGS`)."""

    def draw_ceiling(self, rng: Rng) -> float:
        """The ceiling height (m, to 1 cm): the first draw of every layout's stream."""
        z = round(rng.span(self.ceiling), 2)
        if not 2.0 <= z <= 6.0:
            raise ValueError(f"ceiling must be within 2..6 m, got {z}")
        return z


@dataclass(frozen=True, kw_only=True)
class PanelledParams(LayoutParams):
    """A layout whose walls are split into panels of two alternating materials (all but the maze)."""

    wall_panel_m: float = 4.0
    """Walls are split into panels about this long (m)."""


@dataclass(frozen=True, kw_only=True)
class FloorParams(PanelledParams):
    """An enclosed rectangular floor with obstacles scattered over it and a spawn region kept clear."""

    size: tuple[float, float]
    """(x, y) inner floor size (m), each side scaled by ``1 +- size_jitter``."""
    size_jitter: float = 0.08
    """Relative random change of each side."""
    min_gap: float = 1.0
    """Smallest gap between obstacles, and from the walls (m)."""
    spawn_size: tuple[float, float] = (1.6, 1.6)
    """(x, y) size of the spawn region, placed near the middle and kept clear."""

    def __post_init__(self) -> None:
        if self.size[0] <= 0 or self.size[1] <= 0:
            raise ValueError(f"size must be positive, got {self.size}")

    def draw_size(self, rng: Rng) -> tuple[float, float]:
        """The floor's (x, y) size (m, to 1 cm)."""
        jitter = self.size_jitter
        return (
            round(self.size[0] * rng.uniform(1 - jitter, 1 + jitter), 2),
            round(self.size[1] * rng.uniform(1 - jitter, 1 + jitter), 2),
        )


@dataclass(frozen=True, kw_only=True)
class RoomParams(FloorParams):
    """:func:`sim.worldgen.rooms.room`."""

    size: tuple[float, float] = (24.0, 20.0)
    size_jitter: float = 0.1
    spawn_size: tuple[float, float] = (2.0, 2.0)
    density: float = 6.0
    """Obstacles per 100 m^2 of floor (before rejection: a crowded room may get fewer)."""
    horizontal_fraction: float = 0.35
    """Share of obstacles that are horizontal structures (tables, high tables, signboards, shelves,
    ceiling fans) cutting through the flight band."""
    min_horizontal: int = 3
    """At least this many horizontal structures."""
    obstacle_scale: float = 1.0
    """Multiplies obstacle footprints."""

    def __post_init__(self) -> None:
        super().__post_init__()
        h = self.horizontal_fraction
        if self.density < 0 or not 0.0 <= h <= 1.0 or self.min_horizontal < 0 or self.min_gap < 0:
            raise ValueError(
                "room: density, min_horizontal and min_gap must be >= 0 and horizontal_fraction in 0..1"
            )


@dataclass(frozen=True, kw_only=True)
class PolesParams(FloorParams):
    """:func:`sim.worldgen.rooms.poles`."""

    size: tuple[float, float] = (14.0, 12.0)
    wall_panel_m: float = 2.5
    density: float = 12.0
    """Poles per 100 m^2 of floor."""
    radius: tuple[float, float] = (0.05, 0.25)
    """Pole radius range (m)."""
    square_fraction: float = 0.15
    """Share of square pillars instead of round poles."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.density < 0 or self.radius[0] <= 0 or self.radius[1] < self.radius[0] or self.min_gap < 0:
            raise ValueError("poles: density and min_gap must be >= 0 and 0 < radius[0] <= radius[1]")


@dataclass(frozen=True, kw_only=True)
class CafeParams(FloorParams):
    """:func:`sim.worldgen.cafe.cafe`; ``min_gap`` is the aisle between groups (0.6 of it from the walls)."""

    size: tuple[float, float] = (14.0, 11.0)
    min_gap: float = 0.9
    ceiling: Span = (2.8, 3.3)
    wall_panel_m: float = 3.0
    n_humans: int = 3
    """Walking people (random walk, not avoiding the drone); they start in free floor, away from the
    spawn region."""
    n_tables: int = 9
    """Table groups (before rejection)."""
    high_table_fraction: float = 0.35
    """Share of round high tables (top at 1.05-1.12 m) with stools."""
    n_plants: int = 3
    """Potted plants."""
    n_fans: int = 2
    """Ceiling fans (disc at 1.35-1.45 m)."""
    n_pillars: int = 2
    """Square pillars, floor to ceiling."""
    human_speed: tuple[float, float] = (0.8, 1.4)
    """Walking speed range (m/s)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if min(self.n_humans, self.n_tables, self.n_plants, self.n_fans, self.n_pillars) < 0 or self.min_gap < 0:
            raise ValueError("cafe: counts and min_gap must be >= 0")


@dataclass(frozen=True, kw_only=True)
class HallwayParams(PanelledParams):
    """:func:`sim.worldgen.hallways.hallway`."""

    length: Span = (30.0, 45.0)
    """Inner length (m) or range, >= 8 m."""
    width: Span = (4.0, 6.0)
    """Inner width (m) or range; at least 2.2 m so the spawn keeps its clearance."""
    n_obstacles: int = 0
    """Obstacles set against the walls (crates, cabinets, shelves, tables, signboards, plants),
    leaving at least ``min_passage`` free across."""
    pillar_spacing: float = 0.0
    """Pilasters along both walls every this many metres (0: none)."""
    min_passage: float = 1.4
    """Free width kept beside every obstacle (m)."""
    spawn_yaw_spread_deg: float = 30.0
    """The spawn yaw is 0 +- this."""

    def __post_init__(self) -> None:
        if self.n_obstacles < 0 or self.pillar_spacing < 0 or self.min_passage <= 0:
            raise ValueError("hallway: n_obstacles and pillar_spacing must be >= 0, min_passage > 0")


@dataclass(frozen=True, kw_only=True)
class TurnsHallwayParams(PanelledParams):
    """:func:`sim.worldgen.hallways.turns_hallway`; its geometry follows from these, the seed draws its look."""

    ceiling: Span = 3.0
    width: float = 3.0
    """Inner width (m), >= 2.2."""
    lengths: tuple[float, float, float] = (12.0, 8.0, 10.0)
    """Centre-line lengths of the three segments (m), each >= 4."""
    turns: tuple[str, str] = ("left", "right")
    """Direction of each turn, ``left`` or ``right``."""
    goal_distance: float = 5.0
    """Distance of the goal past the second turn (m), less than the third length - 1."""
    goal_radius: float = 0.75
    """Goal radius (m)."""
    spawn_yaw_spread_deg: float = 5.0
    """The spawn yaw is 0 +- this."""

    def __post_init__(self) -> None:
        if self.width < 2 * SPAWN_CLEARANCE_M + 0.2 or min(self.lengths) < 4.0 or len(self.lengths) != 3:
            raise ValueError(
                f"turns_hallway: width must be >= 2.2 m and 3 lengths >= 4 m, got {self.width}, {self.lengths}"
            )
        if not 0.0 < self.goal_distance < self.lengths[2] - 1.0:
            raise ValueError(
                f"turns_hallway: goal_distance must be in (0, {self.lengths[2] - 1.0}), got {self.goal_distance}"
            )
        for turn in self.turns:
            if turn not in ("left", "right"):
                raise ValueError(f"turns_hallway: turns must be 'left' or 'right', got {turn!r}")


@dataclass(frozen=True, kw_only=True)
class MazeParams(LayoutParams):
    """:func:`sim.worldgen.maze.maze`."""

    cells: tuple[int, int] = (9, 7)
    """(columns, rows), each >= 2."""
    width: tuple[float, float] = (1.6, 2.5)
    """Free width range of a pathway (m)."""
    wall_thickness: float = 0.15
    """Inner wall thickness (m)."""
    straightness: float = 0.6
    """Probability of carrying on straight while carving (0..1): higher, longer corridors."""
    loops: float = 0.1
    """Extra openings per cell (0: a perfect maze)."""
    max_wall_cells: int = 1
    """Wall boxes span at most this many cells (each with its own material)."""
    plaza: int = 0
    """When >= 2, the inner walls of a ``plaza`` x ``plaza`` block of cells around the spawn cell are
    removed, giving an open hall to start in (0: none)."""
    spawn_yaw_spread_deg: float = 5.0
    """The spawn yaw is the pathway direction +- this."""

    def __post_init__(self) -> None:
        nx, ny = self.cells
        w = self.width
        if nx < 2 or ny < 2 or not 0.0 < w[0] <= w[1] or not 0.0 <= self.straightness <= 1.0 or self.loops < 0:
            raise ValueError("maze: cells >= 2x2, 0 < width[0] <= width[1], straightness in 0..1, loops >= 0")
