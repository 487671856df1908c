"""World files: exact round trips of every shipped world and hand-made ones; malformed files fail clearly."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from sim.errors import SimError, UnknownWorldError, WorldFileError
from sim.scene import Box, Cylinder, Goal, Human, Lighting, Material, Region, Sphere, Texture, World
from sim.world_io import dump_world, load_world, loads_world, save_world
from sim.worlds.catalog import CATALOG, resolve_world, world_path


def sample_world() -> World:
    """A small world that uses every part of the schema, with awkward values."""
    mat = Material((0.1, 0.2, 0.3), Texture.BRICK, 0.25)
    return World(
        name='odd "name" \\ with\ttabs\nand lines, ünïcødé',
        boxes=(
            Box((1.0, -2.5, 1.5), (0.2, 4.0, 3.0), 33.3, mat, "wall"),
            Box((1e-05, 2.0 / 3.0, 0.1 + 0.2), (1e-3, 1.5e3, 0.7), -0.0, Material(), "box"),
        ),
        cylinders=(
            Cylinder((3.0, 4.0), 0.1, 0.0, 3.0, Material((1.0, 0.0, 0.5), Texture.WOOD, 2.0), "pole"),
        ),
        spheres=(Sphere((0.0, 0.0, 1.2), 0.3),),
        humans=(Human((2.0, 2.0), 1.1, 1.8, 0.2, 0.1), Human((-2.0, 2.0))),
        spawn=Region((-1.0, 1.0), (-0.5, 0.5), (-math.pi, math.pi)),
        goal=Goal(10.0, 5.0, 0.5),
        floor_z=0.0,
        ceiling_z=3.2,
        floor=Material((0.1, 0.4, 0.1), Texture.NOISE, 0.1),
        ceiling=Material((0.9, 0.9, 0.9), Texture.HEX, 1.0),
        lighting=Lighting((0.1, -0.2, 0.3), 0.2, (1.0, 0.5, 0.25)),
        generator="hand",
        seed=2**40,
        description="a description\nover two lines",
    )


def test_round_trip_of_a_hand_made_world(tmp_path: Path) -> None:
    w = sample_world()
    assert loads_world(dump_world(w)) == w
    path = tmp_path / "w.toml"
    save_world(w, path)
    assert load_world(path) == w
    assert path.read_text(encoding="utf-8") == dump_world(w)


def test_minimal_file_takes_the_defaults() -> None:
    w = loads_world(
        'name = "m"\n[spawn]\nx = [0, 1]\ny = [0, 1]\n[[boxes]]\ncenter = [1, 2, 3]\nsize = [1, 1, 1]\n'
    )
    assert w == World(
        "m", boxes=(Box((1.0, 2.0, 3.0), (1.0, 1.0, 1.0)),), spawn=Region((0.0, 1.0), (0.0, 1.0))
    )
    assert loads_world(dump_world(w)) == w


def test_minimal_world_without_goal_round_trips() -> None:
    w = World("empty")
    text = dump_world(w)
    assert "[goal]" not in text
    assert loads_world(text) == w


@pytest.mark.parametrize("name", list(CATALOG))
def test_every_shipped_world_round_trips(name: str) -> None:
    path = world_path(name)
    w = load_world(path)
    assert w.name == name
    text = dump_world(w)
    assert loads_world(text) == w
    assert text == path.read_text(encoding="utf-8"), "shipped files are in canonical form"


def test_dump_rejects_non_finite_numbers() -> None:
    w = World("bad", boxes=(Box((math.nan, 0.0, 0.0), (1.0, 1.0, 1.0)),))
    with pytest.raises(ValueError, match="finite"):
        dump_world(w)


# ---- malformed files -------------------------------------------------------------------------

GOOD = """\
name = "t"
[spawn]
x = [0.0, 1.0]
y = [0.0, 1.0]

[[boxes]]
center = [0.0, 0.0, 1.0]
size = [1.0, 1.0, 2.0]

[[boxes]]
center = [3.0, 0.0, 1.0]
size = [1.0, 1.0, 2.0]
material = { color = [0.5, 0.5, 0.5], texture = "brick", scale_m = 0.5 }

[[cylinders]]
center = [2.0, 2.0]
radius = 0.1
z_min = 0.0
z_max = 3.0
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "broken.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_good_file_loads(tmp_path: Path) -> None:
    w = load_world(write(tmp_path, GOOD))
    assert len(w.boxes) == 2 and w.boxes[1].material.texture is Texture.BRICK


MALFORMED = [
    # (description, edit of GOOD, entry, field, words in the problem)
    ("missing", ("size = [1.0, 1.0, 2.0]\nmaterial", "material"), "boxes[1]", "size", "missing"),
    ("wrong type", ("radius = 0.1", 'radius = "thin"'), "cylinders[0]", "radius", "wrong type"),
    ("wrong type bool", ("radius = 0.1", "radius = true"), "cylinders[0]", "radius", "wrong type"),
    (
        "wrong length",
        ("center = [3.0, 0.0, 1.0]", "center = [3.0, 0.0]"),
        "boxes[1]",
        "center",
        "wrong length",
    ),
    (
        "negative size",
        (
            "center = [3.0, 0.0, 1.0]\nsize = [1.0, 1.0, 2.0]",
            "center = [3.0, 0.0, 1.0]\nsize = [1.0, -1.0, 2.0]",
        ),
        "boxes[1]",
        "size",
        "positive",
    ),
    (
        "unknown texture",
        ('texture = "brick"', 'texture = "lava"'),
        "boxes[1]",
        "material.texture",
        "unknown texture",
    ),
    ("unknown key", ("radius = 0.1", "radius = 0.1\nradios = 0.2"), "cylinders[0]", "radios", "unknown key"),
    ("unknown top key", ('name = "t"', 'name = "t"\ncolour = 1'), "(top level)", "colour", "unknown key"),
    ("z order", ("z_max = 3.0", "z_max = -1.0"), "cylinders[0]", "z_min", "less than z_max"),
    (
        "colour range",
        ("color = [0.5, 0.5, 0.5]", "color = [0.5, 1.5, 0.5]"),
        "boxes[1]",
        "material.color",
        "0..1",
    ),
    ("missing spawn x", ("x = [0.0, 1.0]\n", ""), "spawn", "x", "missing"),
    ("spawn order", ("x = [0.0, 1.0]", "x = [1.0, 0.0]"), "spawn", "x", "min <= max"),
    ("missing name", ('name = "t"', ""), "(top level)", "name", "missing"),
    ("ceiling", ('name = "t"', 'name = "t"\nceiling_z = -1.0'), "(top level)", "ceiling_z", "greater than"),
    ("not a table", ('name = "t"', 'name = "t"\nlighting = 3'), "(top level)", "lighting", "wrong type"),
    (
        "array expected",
        ("[[cylinders]]\ncenter = [2.0, 2.0]\nradius = 0.1\nz_min = 0.0\nz_max = 3.0\n", ""),
        "(top level)",
        "cylinders",
        "wrong type",
    ),
    (
        "material not table",
        ('material = { color = [0.5, 0.5, 0.5], texture = "brick", scale_m = 0.5 }', "material = 7"),
        "boxes[1]",
        "material",
        "wrong type",
    ),
]


@pytest.mark.parametrize(
    ("what", "edit", "entry", "field", "words"), MALFORMED, ids=[m[0] for m in MALFORMED]
)
def test_malformed_file_names_file_entry_and_field(
    tmp_path: Path, what: str, edit: tuple[str, str], entry: str, field: str, words: str
) -> None:
    old, new = edit
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    if what == "array expected":
        text = "cylinders = 3\n" + text
    path = write(tmp_path, text)
    with pytest.raises(WorldFileError) as info:
        load_world(path)
    err = info.value
    message = str(err)
    assert str(path) in message
    assert entry in message and field in message
    assert words in message
    assert (err.entry, err.field) == (entry, field)
    assert isinstance(err, SimError)


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    line = GOOD.splitlines().index("radius = 0.1") + 1
    path = write(tmp_path, GOOD.replace("radius = 0.1", "radius = = 0.1"))
    with pytest.raises(WorldFileError, match=rf"TOML syntax error.*line {line}\b") as info:
        load_world(path)
    assert str(path) in str(info.value)


def test_unreadable_and_non_utf8_files(tmp_path: Path) -> None:
    with pytest.raises(WorldFileError, match="cannot read"):
        load_world(tmp_path / "absent.toml")
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(WorldFileError, match="UTF-8"):
        load_world(path)


def test_resolve_world_takes_a_name_a_gym_id_a_file_or_a_world(tmp_path: Path) -> None:
    by_name = resolve_world("Env-5")
    assert by_name.name == "Env-5"
    assert resolve_world("UavOA/Env-5-v0") == by_name
    assert resolve_world(world_path("Env-5")) == by_name
    assert resolve_world(by_name) is by_name
    copy = tmp_path / "mine.toml"
    copy.write_text(world_path("Env-5").read_text())
    assert resolve_world(str(copy)) == by_name
    with pytest.raises(UnknownWorldError, match=r"'Env-9'.*Env-1"):
        resolve_world("Env-9")
    with pytest.raises(SimError, match=r"nope\.toml"):
        resolve_world(tmp_path / "nope.toml")
