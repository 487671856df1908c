"""The split: every shipped world as (generator, seed, params), in one table.

* ``Train-01``..``Train-12``: the RL curriculum -- wide empty hallways (01-02), narrower hallways
  with a few obstacles (03-04), sparse rooms (05-06), denser rooms (07-08), a maze (09), poles (10),
  a cafe with 3 people (11), a dense room full of horizontal structures (12).
* ``Env-1``..``Env-6``: test only, the training generators with held-out seeds: rooms (1-3), a maze
  (4), a small enclosed area with poles (5), a cafe with 7 walking people (6).
* ``Hallway``: the energy hallway (straight, two 45-degree turns, a goal after the second).
* ``Depth-01``..``Depth-28``: depth-training data, the training generators with more seeds and
  varied textures, colours and lighting; Depth-25..28 have the turf floor, the one flooring of the
  table that the random draws of Depth-01..24 missed (``floor`` param).
* ``Shift-01``..``Shift-04``: the depth fine-tuning domain, unseen textures and lighting
  (``texture_set="shift"``); no other world uses those textures.

Seeds: Train 101-112, Depth 201-228, Shift 301-304, Hallway 401, Env 9001-9006 (disjoint).

The worlds are generated once and shipped as ``sim/worlds/<Name>.toml`` (``uav-oa sim generate``
or :func:`regenerate_all` rewrites them); :func:`world_path` finds a shipped file. The density
parameters of the test worlds (``density``, ``n_tables``, ``min_gap`` ...) are the knobs for
calibrating against the paper's baselines (``uav-oa sim calibrate``): change them here and regenerate.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path
from typing import Any

from sim.errors import UnknownWorldError
from sim.scene import World
from sim.world_io import load_world, save_world
from sim.worldgen import generate, with_name
from sim.worldgen.looks import floor_material


@dataclass(frozen=True)
class WorldSpec:
    """How one shipped world is made."""

    generator: str
    """Name in :data:`sim.worldgen.GENERATORS`."""
    seed: int
    params: Mapping[str, Any] = field(default_factory=dict)
    """Keyword parameters of the generator."""
    split: str = ""
    """``train``, ``test``, ``energy``, ``depth`` or ``shift``."""

    def build(self, name: str) -> World:
        """Generate the world, named ``name``; a ``floor`` param (a :data:`sim.worldgen.looks.FLOOR_NAMES`
        entry) replaces the drawn floor after generation, leaving layout and every other material as drawn."""
        params = dict(self.params)
        floor = params.pop("floor", None)
        world = generate(self.generator, self.seed, **params)
        if floor is not None:
            world = replace(world, floor=floor_material(str(floor), self.seed))
        return with_name(world, name)


def _spec(generator: str, seed: int, split: str, **params: Any) -> WorldSpec:
    return WorldSpec(generator, seed, params, split)


_WIDE = {"width": (4.5, 6.0)}
_NARROW = {"width": (2.5, 3.2), "pillar_spacing": 5.0}
_SHIFT = {"texture_set": "shift"}

# fmt: off
CATALOG: dict[str, WorldSpec] = {
    # -- training curriculum ---------------------------------------------------------------------------
    "Train-01": _spec("hallway", 101, "train", length=40.0, width=(5.0, 6.0)),
    "Train-02": _spec("hallway", 102, "train", length=50.0, **_WIDE),
    "Train-03": _spec("hallway", 103, "train", length=45.0, **_NARROW, n_obstacles=4),
    "Train-04": _spec("hallway", 104, "train", length=45.0, width=(2.4, 2.8), n_obstacles=7),
    "Train-05": _spec("room", 105, "train", size=(26.0, 22.0), density=1.5),
    "Train-06": _spec("room", 106, "train", size=(28.0, 24.0), density=2.0),
    "Train-07": _spec("room", 107, "train", size=(30.0, 26.0), density=3.0),
    "Train-08": _spec("room", 108, "train", size=(30.0, 26.0), density=3.5),
    "Train-09": _spec("maze", 109, "train", cells=(9, 7), straightness=0.5),
    "Train-10": _spec("poles", 110, "train", size=(18.0, 16.0), density=4.0, wall_panel_m=2.0),
    "Train-11": _spec("cafe", 111, "train", size=(16.0, 12.0), n_tables=7, n_humans=3),
    "Train-12": _spec("room", 112, "train", size=(26.0, 22.0), density=4.0, horizontal_fraction=0.7),
    # -- test (held-out seeds); the density knobs are calibrated against the paper's baselines ---------
    "Env-1": _spec("room", 9001, "test", size=(32.0, 28.0), density=2.5),
    "Env-2": _spec("room", 9002, "test", size=(32.0, 28.0), density=2.75),
    "Env-3": _spec("room", 9003, "test", size=(38.0, 32.0), density=2.2),
    "Env-4": _spec("maze", 9004, "test", cells=(9, 7), straightness=0.4),
    "Env-5": _spec("poles", 9005, "test", size=(20.0, 16.0), density=3.5, wall_panel_m=2.0),
    "Env-6": _spec("cafe", 9006, "test", size=(16.0, 12.0), n_tables=7, n_humans=7),
    # -- energy hallway --------------------------------------------------------------------------------
    "Hallway": _spec("turns_hallway", 401, "energy"),
    # -- depth-training data ---------------------------------------------------------------------------
    "Depth-01": _spec("hallway", 201, "depth", length=35.0, **_WIDE),
    "Depth-02": _spec("hallway", 202, "depth", length=35.0, **_WIDE, pillar_spacing=4.0, n_obstacles=3),
    "Depth-03": _spec("hallway", 203, "depth", length=35.0, **_NARROW, n_obstacles=5),
    "Depth-04": _spec("hallway", 204, "depth", length=35.0, width=(2.4, 2.8), n_obstacles=6,
                      lighting="default"),
    "Depth-05": _spec("turns_hallway", 205, "depth", width=3.5, lengths=(10.0, 10.0, 10.0),
                      turns=("right", "left")),
    "Depth-06": _spec("room", 206, "depth", size=(16.0, 14.0), density=3.0),
    "Depth-07": _spec("room", 207, "depth", size=(20.0, 18.0), density=5.0),
    "Depth-08": _spec("room", 208, "depth", size=(24.0, 20.0), density=6.0),
    "Depth-09": _spec("room", 209, "depth", size=(22.0, 20.0), density=7.0, texture_set="plain"),
    "Depth-10": _spec("room", 210, "depth", size=(20.0, 16.0), density=8.0, horizontal_fraction=0.7),
    "Depth-11": _spec("room", 211, "depth", size=(30.0, 24.0), density=4.0, obstacle_scale=1.3),
    "Depth-12": _spec("room", 212, "depth", size=(14.0, 12.0), density=9.0, obstacle_scale=0.8),
    "Depth-13": _spec("room", 213, "depth", size=(24.0, 22.0), density=6.0, horizontal_fraction=0.5,
                      lighting="default"),
    "Depth-14": _spec("maze", 214, "depth", cells=(8, 8)),
    "Depth-15": _spec("maze", 215, "depth", cells=(10, 6), width=(1.5, 2.0)),
    "Depth-16": _spec("maze", 216, "depth", cells=(7, 7), width=(2.0, 2.5), loops=0.25),
    "Depth-17": _spec("poles", 217, "depth"),
    "Depth-18": _spec("poles", 218, "depth", size=(18.0, 14.0), density=8.0, radius=(0.1, 0.35)),
    "Depth-19": _spec("poles", 219, "depth", size=(12.0, 10.0), density=15.0, square_fraction=0.4),
    "Depth-20": _spec("cafe", 220, "depth", n_humans=2),
    "Depth-21": _spec("cafe", 221, "depth", n_humans=4, size=(16.0, 12.0), n_tables=11),
    "Depth-22": _spec("cafe", 222, "depth", n_humans=5, high_table_fraction=0.7),
    "Depth-23": _spec("cafe", 223, "depth", n_humans=3, size=(12.0, 10.0), n_tables=6, lighting="default"),
    "Depth-24": _spec("room", 224, "depth", size=(18.0, 18.0), density=5.0, min_gap=1.4),
    # floor coverage: every flooring of the table in some depth world (Depth-01..24 drew none of the turf)
    "Depth-25": _spec("room", 225, "depth", size=(20.0, 16.0), density=5.0, floor="turf"),
    "Depth-26": _spec("cafe", 226, "depth", n_humans=3, floor="turf"),
    "Depth-27": _spec("poles", 227, "depth", floor="turf"),
    "Depth-28": _spec("hallway", 228, "depth", length=35.0, **_WIDE, n_obstacles=4, floor="turf"),
    # -- unseen textures and lighting (depth fine-tuning) ----------------------------------------------
    "Shift-01": _spec("room", 301, "shift", size=(20.0, 18.0), density=6.0, **_SHIFT),
    "Shift-02": _spec("hallway", 302, "shift", length=35.0, **_NARROW, n_obstacles=4, **_SHIFT),
    "Shift-03": _spec("cafe", 303, "shift", n_humans=3, **_SHIFT),
    "Shift-04": _spec("maze", 304, "shift", cells=(8, 7), **_SHIFT),
}
# fmt: on
"""Every shipped world by name."""


def world_names(split: str | None = None) -> tuple[str, ...]:
    """Catalog names, all or those of one ``split``."""
    return tuple(n for n, s in CATALOG.items() if split is None or s.split == split)


def build_world(name: str) -> World:
    """Generate a catalog world from its spec (what :func:`regenerate_all` writes)."""
    if name not in CATALOG:
        raise UnknownWorldError(f"unknown world {name!r}; catalog worlds: {', '.join(CATALOG)}")
    return CATALOG[name].build(name)


def source_dir() -> Path:
    """The folder of this module, where the shipped files live in a source checkout."""
    return Path(__file__).resolve().parent


def regenerate_all(out_dir: str | os.PathLike[str] | None = None) -> list[Path]:
    """Generate every catalog world and write ``<out_dir>/<Name>.toml`` (default: next to this module)."""
    out = source_dir() if out_dir is None else Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in CATALOG:
        path = out / f"{name}.toml"
        save_world(build_world(name), path)
        written.append(path)
    return written


def shipped_names() -> tuple[str, ...]:
    """Names of the world files installed with the package."""
    folder = files("sim") / "worlds"
    return tuple(sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")))


def world_path(name: str) -> Path:
    """The installed file of world ``name`` (e.g. ``Env-1``).

    Raises:
        UnknownWorldError: no such shipped world; the message lists the available names.
    """
    resource = files("sim") / "worlds" / f"{name}.toml"
    if "/" in name or "\\" in name or not resource.is_file():
        available = sorted(set(shipped_names()) | set(CATALOG))
        raise UnknownWorldError(f"unknown world {name!r}; available: {', '.join(available)}")
    return Path(str(resource))


def resolve_world(world: str | os.PathLike[str] | World) -> World:
    """A :class:`World` from a world, a world file (``*.toml`` or an existing path), a shipped world's
    name (``Env-1``) or its gymnasium id (``UavOA/Env-1-v0``): the one rule every command uses.

    Raises:
        UnknownWorldError: no such shipped world (the message lists them); SimError: a bad world file.
    """
    if isinstance(world, World):
        return world
    text = os.fspath(world)
    if text.endswith(".toml") or Path(text).exists():
        return load_world(Path(text))
    return load_world(world_path(text.removeprefix("UavOA/").removesuffix("-v0")))
