"""Read and write world files (TOML).

A world file holds one :class:`sim.scene.World`. It is read with :mod:`tomllib`, its tables checked field by
field (:mod:`sim.world_fields`), and written by :mod:`sim.world_writer` (:func:`dump_world`,
:func:`save_world`, importable from here too); ``load_world(dump_world(w)) == w`` holds exactly, because
every float is written with :func:`repr`.

Schema (``format_version = 1``)
===============================

Units are metres, degrees for ``yaw_deg`` and radians for the spawn ``yaw``; the frame is the world
ENU frame (x east, y north, z up from the floor). Numbers may be written as integers or floats;
booleans are not numbers. Every number must be finite. Colours are linear RGB, each in 0..1.
Textures are named by the lower-case :class:`sim.scene.Texture` names (``plain``, ``checker``,
``stripes``, ``brick``, ``noise``, ``wood``, ``tiles``; the shift set ``marble``, ``dots``, ``waves``,
``hex``). A key not listed here is an error. Keys marked *required* must be present; the others default
to the :mod:`sim.scene` defaults (the writer always writes every key)::

    format_version = 1            # optional; if present must be 1
    name = "Env-1"                # required, non-empty string
    generator = "room"            # string: which generator made it ("" if hand-made)
    seed = 9101                   # integer >= 0
    description = "..."           # string
    floor_z = 0.0                 # floor plane height
    ceiling_z = 3.1               # ceiling plane height, > floor_z

    [floor]                       # material of the floor plane (see "material" below)
    [ceiling]                     # material of the ceiling plane

    [lighting]
    direction = [0.3, 0.5, 1.0]   # towards the light, not all zero
    ambient = 0.35                # >= 0
    color = [1.0, 1.0, 1.0]       # each >= 0

    [spawn]                       # required: axis-aligned spawn region
    x = [-1.0, 1.0]               # required: [min, max], min <= max
    y = [-1.0, 1.0]               # required: [min, max], min <= max
    yaw = [-3.14159, 3.14159]     # [min, max] radians, min <= max

    [goal]                        # optional: the goal disc
    x = 20.0                      # required
    y = 5.0                       # required
    radius_m = 0.75               # > 0

    [[boxes]]                     # any number of boxes, in order
    kind = "wall"                 # string: what it depicts
    center = [0.0, 10.1, 1.5]     # required: [x, y, z]
    size = [20.4, 0.2, 3.0]       # required: full extents along the box's own x, y, z; each > 0
    yaw_deg = 0.0                 # rotation about z
    material = { color = [0.8, 0.8, 0.7], texture = "brick", scale_m = 0.5 }

    [[cylinders]]                 # vertical capped cylinders
    kind = "pole"
    center = [2.0, 3.0]           # required: [x, y]
    radius = 0.1                  # required, > 0
    z_min = 0.0                   # required
    z_max = 3.0                   # required, > z_min
    material = { ... }

    [[spheres]]
    kind = "sphere"
    center = [1.0, 2.0, 1.2]      # required: [x, y, z]
    radius = 0.3                  # required, > 0
    material = { ... }

    [[humans]]                    # people that random-walk (see sim.scene.Human)
    start = [3.0, 4.0]            # required: [x, y]
    speed_m_s = 1.2               # >= 0
    height_m = 1.75               # > 0
    body_radius_m = 0.22          # > 0
    head_radius_m = 0.11          # > 0
    material = { ... }            # clothes
    skin = { ... }                # head

A *material* is a table (inline or not) with ``color = [r, g, b]`` (each in 0..1),
``texture = "name"`` and ``scale_m`` (texture period, > 0); each key is optional.

Errors
------
Every problem raises :class:`sim.errors.WorldFileError`; its message names the file, the entry
(``(top level)``, ``floor``, ``spawn``, ``boxes[3]`` with entries numbered from 0 in file order) and the
field (``size``, ``material.texture``) and says what is wrong: missing, wrong type, wrong length,
out of range (negative size, ...), unknown texture name, unknown key, ``z_min >= z_max``, a TOML
syntax error with its line and column, or a world too large to load (:data:`MAX_FILE_BYTES`,
:data:`MAX_PRIMITIVES`: checked before parsing and before building, so a huge file fails at once).

Progress
--------
Large worlds (:data:`PROGRESS_MIN_BYTES`, :data:`PROGRESS_MIN_PRIMITIVES`) take a second or more; their
parse and check report to a :class:`sim.progress.Progress` callback, by default a bar on stderr.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from sim.errors import WorldFileError
from sim.progress import Progress, StderrProgress
from sim.scene import Box, Cylinder, Goal, Human, Lighting, Material, Region, Sphere, World
from sim.world_fields import (
    FORMAT_VERSION,
    INT64_MAX,
    MATERIAL_KEYS,
    TOP,
    Entry,
    array_of_tables,
    material_from,
    table,
)
from sim.world_writer import dump_world, save_world

__all__ = [
    "FORMAT_VERSION",
    "MAX_FILE_BYTES",
    "MAX_PRIMITIVES",
    "PROGRESS_MIN_BYTES",
    "PROGRESS_MIN_PRIMITIVES",
    "dump_world",
    "load_world",
    "loads_world",
    "save_world",
    "world_from_dict",
]

MAX_FILE_BYTES = 8 << 20
"""Largest world file read, checked before the file is read whole and before it is parsed. The largest
shipped file is 23 KB (Depth-10); the writer spends ~200 bytes per box, so 8 MiB holds
:data:`MAX_PRIMITIVES` twice over in long-hand tables with comments. tomllib parses ~2 MB/s on this 2-core
machine, so the largest allowed file parses in ~4 s (7.7 MB: 4.1 s); a 40 MB file (200,000 boxes) took
22 s to parse and 31 s to load, and one of 10**6 boxes was reported at 400 s and 4.4 GB without a line."""

MAX_PRIMITIVES = 20_000
"""Most ``[[boxes]]``, ``[[cylinders]]``, ``[[spheres]]`` and ``[[humans]]`` entries in one world, counted
right after parsing, before any entry is checked or built. The largest shipped world (Depth-10) has 125:
this is 160 times that. Measured here, 20,000 boxes (4 MB) load in 2.2 s (1.6 s parse, 0.4 s check and
build, 0.2 s compile and grid) and add 37 MB; 200,000 took 31 s and 330 MB."""

PROGRESS_MIN_BYTES = 2 << 20
"""Text at least this large reports its parse (~1 s here, the slowest step of a load); below it a load
takes well under a second and stays quiet."""

PROGRESS_MIN_PRIMITIVES = 10_000
"""A world with at least this many entries reports their check and build (~0.3 s more, after a parse of
~1 s), one update per :data:`_PROGRESS_EVERY` entries."""

_PROGRESS_EVERY = 1000

_T = TypeVar("_T")


_TOP_KEYS = (
    "format_version",
    "name",
    "generator",
    "seed",
    "description",
    "floor_z",
    "ceiling_z",
    "floor",
    "ceiling",
    "lighting",
    "spawn",
    "goal",
    "boxes",
    "cylinders",
    "spheres",
    "humans",
)
_BOX_KEYS = ("kind", "center", "size", "yaw_deg", "material")
_CYLINDER_KEYS = ("kind", "center", "radius", "z_min", "z_max", "material")
_SPHERE_KEYS = ("kind", "center", "radius", "material")
_HUMAN_KEYS = ("start", "speed_m_s", "height_m", "body_radius_m", "head_radius_m", "material", "skin")
_LIGHTING_KEYS = ("direction", "ambient", "color")
_SPAWN_KEYS = ("x", "y", "yaw")
_GOAL_KEYS = ("x", "y", "radius_m")

_DEFAULT_WORLD = World(name="default")
_DEFAULT_BOX = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
_DEFAULT_CYLINDER = Cylinder((0.0, 0.0), 1.0, 0.0, 1.0)
_DEFAULT_SPHERE = Sphere((0.0, 0.0, 0.0), 1.0)
_DEFAULT_HUMAN = Human((0.0, 0.0))


def _box_from(e: Entry) -> Box:
    cx, cy, cz = e.vector("center", 3)
    size = e.vector("size", 3)
    for s in size:
        if s <= 0.0:
            e.fail("size", f"each extent must be positive, got {list(size)!r}")
    return Box(
        center=(cx, cy, cz),
        size=(size[0], size[1], size[2]),
        yaw_deg=e.number("yaw_deg", _DEFAULT_BOX.yaw_deg),
        material=e.material("material", _DEFAULT_BOX.material),
        kind=e.string("kind", _DEFAULT_BOX.kind),
    )


def _cylinder_from(e: Entry) -> Cylinder:
    cx, cy = e.vector("center", 2)
    radius = e.positive("radius", e.number("radius"))
    z_min = e.number("z_min")
    z_max = e.number("z_max")
    if z_min >= z_max:
        e.fail("z_min", f"z_min ({z_min!r}) must be less than z_max ({z_max!r})")
    return Cylinder(
        center=(cx, cy),
        radius=radius,
        z_min=z_min,
        z_max=z_max,
        material=e.material("material", _DEFAULT_CYLINDER.material),
        kind=e.string("kind", _DEFAULT_CYLINDER.kind),
    )


def _sphere_from(e: Entry) -> Sphere:
    cx, cy, cz = e.vector("center", 3)
    return Sphere(
        center=(cx, cy, cz),
        radius=e.positive("radius", e.number("radius")),
        material=e.material("material", _DEFAULT_SPHERE.material),
        kind=e.string("kind", _DEFAULT_SPHERE.kind),
    )


def _human_from(e: Entry) -> Human:
    sx, sy = e.vector("start", 2)
    d = _DEFAULT_HUMAN
    return Human(
        start=(sx, sy),
        speed_m_s=e.non_negative("speed_m_s", e.number("speed_m_s", d.speed_m_s)),
        height_m=e.positive("height_m", e.number("height_m", d.height_m)),
        body_radius_m=e.positive("body_radius_m", e.number("body_radius_m", d.body_radius_m)),
        head_radius_m=e.positive("head_radius_m", e.number("head_radius_m", d.head_radius_m)),
        material=e.material("material", d.material),
        skin=e.material("skin", d.skin),
    )


def _plane_material(e: Entry | None, default: Material) -> Material:
    return default if e is None else material_from(e, default)


def _lighting_from(e: Entry | None) -> Lighting:
    d = _DEFAULT_WORLD.lighting
    if e is None:
        return d
    direction = e.vector("direction", 3, d.direction)
    if all(v == 0.0 for v in direction):
        e.fail("direction", "must not be all zero")
    color = e.vector("color", 3, d.color)
    if any(c < 0.0 for c in color):
        e.fail("color", f"components must not be negative, got {list(color)!r}")
    return Lighting(
        direction=(direction[0], direction[1], direction[2]),
        ambient=e.non_negative("ambient", e.number("ambient", d.ambient)),
        color=(color[0], color[1], color[2]),
    )


_PRIMITIVE_KEYS = ("boxes", "cylinders", "spheres", "humans")


def _count_primitives(source: str, data: Mapping[str, Any]) -> int:
    """The entries of the primitive arrays; more than :data:`MAX_PRIMITIVES` fails before any is built."""
    counts = {key: len(data[key]) for key in _PRIMITIVE_KEYS if isinstance(data.get(key), list)}
    total = sum(counts.values())
    if total > MAX_PRIMITIVES:
        detail = ", ".join(f"{n} {key}" for key, n in counts.items() if n)
        raise WorldFileError(source, TOP, "", f"too many primitives: {total} ({detail}); a world may hold "
                             f"at most {MAX_PRIMITIVES}")
    return total


class _Ticker:
    """Counts built entries and reports every :data:`_PROGRESS_EVERY` of them (``progress`` None: silent)."""

    def __init__(self, progress: Progress | None, stage: str, total: int) -> None:
        self.progress = progress
        self.stage = stage
        self.total = total
        self.done = 0
        if progress is not None:
            progress(stage, 0, total)

    def tick(self) -> None:
        self.done += 1
        if self.progress is not None and (self.done % _PROGRESS_EVERY == 0 or self.done == self.total):
            self.progress(self.stage, self.done, self.total)


def _built(
    source: str, top: dict[str, Any], key: str, allowed: tuple[str, ...], build: Callable[[Entry], _T],
    ticker: _Ticker,
) -> tuple[_T, ...]:
    """Every entry of the array of tables ``key``, checked and built in file order."""
    out = []
    for e in array_of_tables(source, top, key, allowed):
        out.append(build(e))
        ticker.tick()
    return tuple(out)


def _stage(source: str, what: str) -> str:
    return f"{Path(source).name}: {what}"


def world_from_dict(data: Mapping[str, Any], source: str = "<data>", progress: Progress | None = None) -> World:
    """Build a :class:`World` from parsed TOML data, checking it against the schema above.

    ``source`` names the file in error messages. A world of :data:`PROGRESS_MIN_PRIMITIVES` or more
    reports its check to ``progress`` (default: a bar on stderr); more than :data:`MAX_PRIMITIVES` fails.
    """
    total = _count_primitives(source, data)
    reporter = None
    if total >= PROGRESS_MIN_PRIMITIVES:
        reporter = progress if progress is not None else StderrProgress()
    try:
        return _world_from(source, data, _Ticker(reporter, _stage(source, "checking entries"), total))
    finally:
        if isinstance(reporter, StderrProgress):
            reporter.close()


def _world_from(source: str, data: Mapping[str, Any], ticker: _Ticker) -> World:
    top = Entry(source, TOP, dict(data), _TOP_KEYS)
    version = top.integer("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        top.fail("format_version", f"unsupported version {version} (this reader knows {FORMAT_VERSION})")
    name = top.string("name")
    if not name:
        top.fail("name", "must not be empty")
    seed = top.integer("seed", 0)
    if not 0 <= seed <= INT64_MAX:
        top.fail("seed", f"must be in 0..2**63-1, got {seed}")
    floor_z = top.number("floor_z", _DEFAULT_WORLD.floor_z)
    ceiling_z = top.number("ceiling_z", _DEFAULT_WORLD.ceiling_z)
    if ceiling_z <= floor_z:
        top.fail("ceiling_z", f"must be greater than floor_z ({floor_z!r}), got {ceiling_z!r}")

    floor_e = table(source, top.data, "floor", MATERIAL_KEYS)
    ceiling_e = table(source, top.data, "ceiling", MATERIAL_KEYS)
    spawn_e = table(source, top.data, "spawn", _SPAWN_KEYS)
    if spawn_e is None:
        top.fail("spawn", "missing (required)")
    goal_e = table(source, top.data, "goal", _GOAL_KEYS)
    goal = None
    if goal_e is not None:
        goal = Goal(
            x=goal_e.number("x"),
            y=goal_e.number("y"),
            radius_m=goal_e.positive("radius_m", goal_e.number("radius_m", Goal(0.0, 0.0).radius_m)),
        )
    default_region = _DEFAULT_WORLD.spawn
    spawn = Region(
        x=spawn_e.interval("x"),
        y=spawn_e.interval("y"),
        yaw=spawn_e.interval("yaw", default_region.yaw),
    )

    return World(
        name=name,
        boxes=_built(source, top.data, "boxes", _BOX_KEYS, _box_from, ticker),
        cylinders=_built(source, top.data, "cylinders", _CYLINDER_KEYS, _cylinder_from, ticker),
        spheres=_built(source, top.data, "spheres", _SPHERE_KEYS, _sphere_from, ticker),
        humans=_built(source, top.data, "humans", _HUMAN_KEYS, _human_from, ticker),
        spawn=spawn,
        goal=goal,
        floor_z=floor_z,
        ceiling_z=ceiling_z,
        floor=_plane_material(floor_e, _DEFAULT_WORLD.floor),
        ceiling=_plane_material(ceiling_e, _DEFAULT_WORLD.ceiling),
        lighting=_lighting_from(table(source, top.data, "lighting", _LIGHTING_KEYS)),
        generator=top.string("generator", _DEFAULT_WORLD.generator),
        seed=seed,
        description=top.string("description", _DEFAULT_WORLD.description),
    )


def _too_large(source: str, size: str) -> WorldFileError:
    return WorldFileError(source, "", "", f"too large: {size}; a world file may hold at most "
                          f"{MAX_FILE_BYTES >> 20} MiB")


def _mib(n: int) -> str:
    return f"{n / (1 << 20):.1f} MiB"


def loads_world(text: str, source: str = "<string>", progress: Progress | None = None) -> World:
    """Parse a world from TOML text; ``source`` names it in error messages.

    Text over :data:`MAX_FILE_BYTES` fails before parsing; from :data:`PROGRESS_MIN_BYTES` on the parse
    is reported to ``progress`` (default: a bar on stderr), as is the check of a large world.
    """
    size = len(text) if len(text) > MAX_FILE_BYTES else len(text.encode("utf-8"))
    if size > MAX_FILE_BYTES:
        raise _too_large(source, _mib(size))
    reporter = None
    if size >= PROGRESS_MIN_BYTES:
        reporter = progress if progress is not None else StderrProgress()
        reporter(_stage(source, "parsing TOML"), 0, size)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise WorldFileError(source, "", "", f"TOML syntax error: {err}") from err
    finally:
        if reporter is not None:
            reporter(_stage(source, "parsing TOML"), size, size)
    return world_from_dict(data, source, progress)


def _read_bounded(path: str | os.PathLike[str], source: str) -> bytes:
    """The file's bytes; over :data:`MAX_FILE_BYTES` fails without reading it (or past the cap, when its
    size is unknown: a pipe, ``/dev/zero``)."""
    try:
        size = os.stat(path).st_size
        if size > MAX_FILE_BYTES:
            raise _too_large(source, _mib(size))
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise WorldFileError(source, "", "", f"cannot read the file: {err.strerror or err}") from err
    if len(raw) > MAX_FILE_BYTES:
        raise _too_large(source, f"more than {MAX_FILE_BYTES >> 20} MiB")
    return raw


def load_world(path: str | os.PathLike[str], progress: Progress | None = None) -> World:
    """Read a world file. Raises :class:`WorldFileError` naming the file, entry and field on any problem.

    A large file reports its parse and check to ``progress`` (default: a bar on stderr).
    """
    source = os.fspath(path)
    raw = _read_bounded(path, source)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise WorldFileError(source, "", "", f"not UTF-8 text (byte {err.start})") from err
    return loads_world(text, source, progress)
