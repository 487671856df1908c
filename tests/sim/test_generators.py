"""World generators and the catalog: determinism, the split, free spawn regions, shipped files stable."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from flight.commands import CommandConfig
from flight.reward import DRONE_RADIUS_M
from sim.errors import UnknownWorldError
from sim.scene import SHIFT_TEXTURES, Box, Cylinder, Material, Sphere, World
from sim.world_io import dump_world, load_world
from sim.worldgen import GENERATORS, generate
from sim.worldgen.clearance import (
    FLIGHT_BAND,
    FLIGHT_Z,
    SPAWN_CLEARANCE_M,
    clearance,
    clearance_rows,
    spawn_points,
    world_rows,
)
from sim.worldgen.furniture import HORIZONTAL_KINDS
from sim.worldgen.rng import Rng
from sim.worlds.catalog import CATALOG, build_world, regenerate_all, world_names, world_path

SMALL: dict[str, dict[str, object]] = {
    "hallway": {"n_obstacles": 3, "pillar_spacing": 5.0, "width": 3.0},
    "turns_hallway": {},
    "room": {"size": (16.0, 14.0), "density": 5.0},
    "maze": {"cells": (6, 5)},
    "poles": {},
    "cafe": {"n_humans": 4},
}


@cache
def shipped(name: str) -> World:
    return load_world(world_path(name))


def materials(world: World) -> list[Material]:
    out = [world.floor, world.ceiling]
    prims: list[Box | Cylinder | Sphere] = [*world.boxes, *world.cylinders, *world.spheres]
    out += [p.material for p in prims]
    for h in world.humans:
        out += [h.material, h.skin]
    return out


def z_range(p: Box | Cylinder | Sphere) -> tuple[float, float]:
    if isinstance(p, Box):
        return p.center[2] - p.size[2] / 2, p.center[2] + p.size[2] / 2
    if isinstance(p, Cylinder):
        return p.z_min, p.z_max
    return p.center[2] - p.radius, p.center[2] + p.radius


# ---- generators ------------------------------------------------------------------------------


def test_every_generator_is_exercised() -> None:
    assert set(SMALL) == set(GENERATORS)


@pytest.mark.parametrize("name", list(GENERATORS))
def test_same_seed_same_world_different_seed_different_world(name: str) -> None:
    a = generate(name, 7, **SMALL[name])
    assert generate(name, 7, **SMALL[name]) == a
    assert dump_world(generate(name, 7, **SMALL[name])) == dump_world(a)
    assert generate(name, 8, **SMALL[name]) != a
    assert a.generator == name and a.seed == 7


def test_texture_set_changes_the_look_not_the_layout() -> None:
    a = generate("room", 3, size=(16.0, 14.0))
    b = generate("room", 3, size=(16.0, 14.0), texture_set="shift")
    assert [p.center for p in a.boxes] == [p.center for p in b.boxes]
    assert a.boxes != b.boxes
    assert all(m.texture in SHIFT_TEXTURES for m in materials(b))
    assert not any(m.texture in SHIFT_TEXTURES for m in materials(a))


def test_unknown_generator_and_parameter_are_value_errors() -> None:
    with pytest.raises(ValueError, match="unknown generator 'castle'"):
        generate("castle", 1)
    with pytest.raises(ValueError, match="'room' has no parameter 'densty'"):
        generate("room", 1, densty=3.0)
    with pytest.raises(ValueError, match="seed"):
        generate("room", -1)
    with pytest.raises(ValueError, match="texture_set"):
        generate("room", 1, texture_set="neon")
    with pytest.raises(ValueError, match="width"):
        generate("hallway", 1, width=1.5)
    with pytest.raises(ValueError, match="too small"):
        generate("room", 1, size=(3.0, 3.0), size_jitter=0.0)


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("room", {"density": -1.0}, "room: density"),
        ("room", {"size": (0.0, 5.0)}, "size must be positive"),
        ("room", {"ceiling": 8.0}, "ceiling must be within"),
        ("poles", {"radius": (0.3, 0.1)}, "poles: density"),
        ("cafe", {"n_tables": -1}, "cafe: counts"),
        ("hallway", {"min_passage": 0.0}, "hallway: n_obstacles"),
        ("turns_hallway", {"turns": ("left", "up")}, "turns must be 'left' or 'right'"),
        ("turns_hallway", {"goal_distance": 9.5}, "goal_distance"),
        ("maze", {"cells": (1, 5)}, "maze: cells"),
    ],
)
def test_every_layout_refuses_a_parameter_out_of_range(name: str, params: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        generate(name, 1, **params)


def test_flight_band_is_around_the_commanded_altitude() -> None:
    """The spawn check and the horizontal structures use the altitude the drone is commanded to hold."""
    assert FLIGHT_BAND == (0.9, 1.5)
    assert FLIGHT_Z == CommandConfig().altitude_m == 1.2
    assert (FLIGHT_BAND[0] + FLIGHT_BAND[1]) / 2 == pytest.approx(FLIGHT_Z)


def test_maze_plaza_opens_a_hall_at_the_spawn() -> None:
    plain = generate("maze", 5, cells=(6, 5))
    hall = generate("maze", 5, cells=(6, 5), plaza=3)
    assert len(hall.boxes) < len(plain.boxes)
    assert hall.spawn == plain.spawn


def test_rng_stream_is_pinned() -> None:
    # the shipped files depend on this sequence; random.Random.random is stable across Python versions
    r = Rng(0)
    assert [round(r.random(), 12) for _ in range(2)] == [round(v, 12) for v in _PINNED]


_PINNED = (0.6555531012686906, 0.10018501664323909)


def test_clearance_matches_analytic_distances() -> None:
    w = World(
        "c",
        boxes=(Box((0.0, 0.0, 1.0), (2.0, 2.0, 2.0), 45.0),),
        cylinders=(Cylinder((10.0, 0.0), 0.5, 0.0, 1.0),),
        spheres=(Sphere((0.0, 10.0, 1.0), 1.0),),
    )
    pts = [(3.0, 0.0, 1.0), (0.0, 0.0, 1.0), (10.0, 2.0, 0.5), (10.0, 0.0, 3.0), (0.0, 13.0, 1.0)]
    got = clearance(w, pts)
    want = [
        min(3.0 - math.sqrt(2.0), math.hypot(10.0 - 3.0, 0.0) - 0.5),  # rotated box corner points at x
        -1.0,
        1.5,
        2.0,
        2.0,
    ]
    np.testing.assert_allclose(got, want, atol=1e-9)


# ---- the catalog -----------------------------------------------------------------------------


def test_catalog_holds_the_split() -> None:
    names = set(CATALOG)
    assert {f"Train-{i:02d}" for i in range(1, 13)} <= names
    assert {f"Env-{i}" for i in range(1, 7)} <= names
    assert {f"Depth-{i:02d}" for i in range(1, 29)} <= names
    assert {f"Shift-{i:02d}" for i in range(1, 5)} <= names
    assert "Hallway" in names
    gens = {n: s.generator for n, s in CATALOG.items()}
    assert [gens[f"Env-{i}"] for i in range(1, 7)] == ["room", "room", "room", "maze", "poles", "cafe"]
    assert gens["Hallway"] == "turns_hallway"
    assert [gens[f"Train-{i:02d}"] for i in range(1, 13)] == (
        ["hallway"] * 4 + ["room"] * 4 + ["maze", "poles", "cafe", "room"]
    )
    assert len(world_names("test")) == 6


def test_depth_worlds_cover_every_flooring() -> None:
    """The depth network must see every floor a world can draw: each entry of the flooring table is the
    floor of some Depth-* world (same texture, colour within the draw's jitter)."""
    from sim.world_io import load_world
    from sim.worldgen.looks import FLOOR_NAMES, FLOORS
    from sim.worlds.catalog import world_path

    floors = [load_world(world_path(n)).floor for n in world_names("depth")]
    for name, (color, texture, _scale) in zip(FLOOR_NAMES, FLOORS, strict=True):
        assert any(f.texture == texture and max(abs(a - b) for a, b in zip(f.color, color, strict=True)) <= 0.05
                   for f in floors), f"no Depth-* world has the {name} floor"


def test_floor_param_replaces_only_the_floor() -> None:
    from sim.worldgen.looks import floor_material
    from sim.worlds.catalog import WorldSpec

    plain = WorldSpec("room", 225, {"size": (20.0, 16.0)}).build("a")
    turf = WorldSpec("room", 225, {"size": (20.0, 16.0), "floor": "turf"}).build("a")
    assert turf.floor == floor_material("turf", 225) and turf.floor != plain.floor
    assert turf.boxes == plain.boxes and turf.ceiling == plain.ceiling and turf.lighting == plain.lighting
    with pytest.raises(ValueError, match="unknown floor 'lawn'"):
        floor_material("lawn", 1)


def test_test_seeds_are_held_out() -> None:
    test_seeds = {CATALOG[n].seed for n in world_names("test")}
    other = {s.seed for n, s in CATALOG.items() if s.split != "test"}
    assert not test_seeds & other
    assert len({s.seed for s in CATALOG.values()}) == len(CATALOG)


@pytest.mark.parametrize("name", list(CATALOG))
def test_shipped_world_loads_and_equals_what_the_catalog_makes(name: str) -> None:
    spec = CATALOG[name]
    w = shipped(name)
    assert (w.name, w.generator, w.seed) == (name, spec.generator, spec.seed)
    assert dump_world(build_world(name)) == world_path(name).read_text(encoding="utf-8")
    assert 2.8 <= w.ceiling_z <= 3.5
    assert w.floor_z == 0.0


@pytest.mark.parametrize("name", list(CATALOG))
def test_spawn_region_is_clear_and_the_world_enclosed(name: str) -> None:
    w = shipped(name)
    pts = spawn_points(w.spawn, n=9)
    assert clearance(w, pts).min() >= SPAWN_CLEARANCE_M - 1e-9
    # every horizontal ray at flight height from the spawn centre ends at an obstacle inside the bounds
    rows = world_rows(w, include_humans=False)
    x0, x1, y0, y1 = w.bounds()
    origin = np.array([sum(w.spawn.x) / 2, sum(w.spawn.y) / 2, 1.2])
    angles = np.linspace(-math.pi, math.pi, 72, endpoint=False)
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    t = np.zeros(len(angles))
    for _ in range(300):  # sphere tracing
        c = clearance_rows(rows, origin + dirs * t[:, None])
        if np.all(c <= 1e-3):
            break
        t = t + np.where(c > 1e-3, c, 0.0)
    end = origin + dirs * t[:, None]
    assert np.all(clearance_rows(rows, end) <= 2e-3), "a ray escaped: the world is not enclosed"
    assert np.all((end[:, 0] >= x0) & (end[:, 0] <= x1) & (end[:, 1] >= y0) & (end[:, 1] <= y1))


@pytest.mark.parametrize("name", world_names("test"))
def test_test_worlds_have_at_least_50_primitives(name: str) -> None:
    assert shipped(name).primitive_count >= 50


@pytest.mark.parametrize("name", [n for n, s in CATALOG.items() if s.generator in ("room", "cafe")])
def test_rooms_have_horizontal_structures_in_the_flight_band(name: str) -> None:
    w = shipped(name)
    lo, hi = FLIGHT_BAND
    prims: list[Box | Cylinder] = [*w.boxes, *w.cylinders]
    horizontal = [p for p in prims if p.kind in HORIZONTAL_KINDS]
    in_band = [p for p in horizontal if z_range(p)[1] > lo and z_range(p)[0] < hi]
    assert in_band, "no horizontal structure cuts the flight band"
    # and at flight height they really are obstacles: the drone sphere touches them somewhere in the band
    for p in in_band:
        z0, z1 = z_range(p)
        assert z1 >= lo - DRONE_RADIUS_M and z0 <= hi + DRONE_RADIUS_M


def test_people_counts_and_free_starts() -> None:
    assert len(shipped("Env-6").humans) == 7
    assert len(shipped("Train-11").humans) == 3
    for name, spec in CATALOG.items():
        w = shipped(name)
        if spec.generator != "cafe":
            assert not w.humans
        for h in w.humans:
            d = clearance(w, [(h.start[0], h.start[1], 1.0)], include_humans=False)[0]
            assert d > h.body_radius_m + 0.05


def test_shift_textures_only_in_shift_worlds() -> None:
    for name in CATALOG:
        textures = {m.texture for m in materials(shipped(name))}
        if name.startswith("Shift-"):
            assert textures <= SHIFT_TEXTURES, name
            assert shipped(name).lighting.ambient < 0.25
        else:
            assert not textures & SHIFT_TEXTURES, name


def test_energy_hallway_has_a_reachable_goal_after_the_turns() -> None:
    w = shipped("Hallway")
    assert w.goal is not None
    assert clearance(w, [(w.goal.x, w.goal.y, 1.2)])[0] > 1.0
    assert w.goal.x > 20.0 and abs(w.spawn.yaw[0]) < 0.2 and abs(w.spawn.yaw[1]) < 0.2
    assert w.spawn.x[1] < 3.0


def test_regenerate_all_writes_every_world(tmp_path: object) -> None:
    from pathlib import Path

    out = Path(str(tmp_path))
    written = regenerate_all(out)
    assert sorted(p.name for p in written) == sorted(f"{n}.toml" for n in CATALOG)
    assert (out / "Env-1.toml").read_text(encoding="utf-8") == world_path("Env-1").read_text(encoding="utf-8")


def test_world_path_of_an_unknown_name_lists_the_names() -> None:
    with pytest.raises(UnknownWorldError, match=r"unknown world 'Env-9'.*Env-1.*Train-01"):
        world_path("Env-9")
    with pytest.raises(LookupError):
        world_path("../scene")
