"""Size caps of world files and of the ray-caster grid: an oversized world fails at once with one line
(before it is parsed or built, at the CLI too); a large but allowed one shows its progress."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sim.errors import WorldFileError
from sim.scene import Box, compile_primitives
from sim.world_io import load_world, loads_world, world_from_dict
from sim.worlds.catalog import world_path

ROOT = Path(__file__).resolve().parents[2]
CLI = (sys.executable, "-m", "uav_oa.cli")
HEAD = 'name = "big"\n[spawn]\nx = [0, 1]\ny = [0, 1]\n'
SPHERE = "[[spheres]]\ncenter = [0, 0, 1]\nradius = 0.5\n"
QUICK_S = 1.0
"""A refusal takes milliseconds; a parse or build of the refused world would take seconds."""
MAX_BYTES = 8 << 20
MAX_PRIMS = 20_000
"""The caps the messages name (sim.world_io.MAX_FILE_BYTES, MAX_PRIMITIVES; checked below)."""


def test_the_caps_are_the_documented_ones() -> None:
    from sim.grid import MAX_ITEMS
    from sim.world_io import MAX_FILE_BYTES, MAX_PRIMITIVES, PROGRESS_MIN_BYTES, PROGRESS_MIN_PRIMITIVES

    assert (MAX_FILE_BYTES, MAX_PRIMITIVES) == (MAX_BYTES, MAX_PRIMS)
    assert (PROGRESS_MIN_BYTES, PROGRESS_MIN_PRIMITIVES, MAX_ITEMS) == (2 << 20, 10_000, 1 << 21)


def no_parse(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(text: str) -> Any:
        raise AssertionError("an oversized world was parsed")

    monkeypatch.setattr("sim.world_io.tomllib.loads", refuse)


def one_line(err: pytest.ExceptionInfo[WorldFileError]) -> str:
    message = str(err.value)
    assert "\n" not in message
    return message


def test_an_oversized_file_fails_before_it_is_read_or_parsed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:
        fh.truncate(MAX_BYTES + 1)  # sparse: costs nothing to make
    no_parse(monkeypatch)
    t0 = time.perf_counter()
    with pytest.raises(WorldFileError) as err:
        load_world(big)
    assert time.perf_counter() - t0 < QUICK_S
    assert one_line(err) == f"{big}: too large: 8.0 MiB; a world file may hold at most 8 MiB"


def test_oversized_text_fails_before_it_is_parsed(monkeypatch: pytest.MonkeyPatch) -> None:
    no_parse(monkeypatch)
    with pytest.raises(WorldFileError, match=r"^<string>: too large: 8\.0 MiB; a world file may hold at most 8 MiB$"):
        loads_world(HEAD + "#" * MAX_BYTES)
    # the cap counts UTF-8 bytes, not characters
    with pytest.raises(WorldFileError, match="too large"):
        loads_world(HEAD + "#" + "é" * (MAX_BYTES // 2))


def test_a_pipe_is_read_only_up_to_the_cap(tmp_path: Path) -> None:
    """A file whose size stat cannot tell (a FIFO; /dev/zero alike) is not read to its end."""
    fifo = tmp_path / "world.toml"
    os.mkfifo(fifo)
    written = []

    def feed() -> None:
        chunk = b"#" * (1 << 20)
        try:
            with fifo.open("wb") as fh:
                for _ in range(MAX_BYTES // len(chunk) + 8):
                    fh.write(chunk)
                    written.append(len(chunk))
        except BrokenPipeError:
            written.append(-1)

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    with pytest.raises(WorldFileError) as err:
        load_world(fifo)
    writer.join(timeout=10)
    assert one_line(err) == f"{fifo}: too large: more than 8 MiB; a world file may hold at most 8 MiB"
    assert written[-1] == -1  # the reader hung up before the writer was done


def test_too_many_primitives_fail_before_any_is_checked_or_built() -> None:
    spawn = {"x": [0, 1], "y": [0, 1]}
    bad: list[dict[str, Any]] = [{}]  # missing "center": an error only a check would find
    data = {"name": "big", "spawn": spawn, "boxes": bad * 7_000, "cylinders": bad * 7_000, "spheres": bad * 6_000,
            "humans": bad}
    t0 = time.perf_counter()
    with pytest.raises(WorldFileError) as err:
        world_from_dict(data, "big.toml")
    assert time.perf_counter() - t0 < QUICK_S
    assert one_line(err) == ("big.toml: (top level): too many primitives: 20001 (7000 boxes, 7000 cylinders, "
                             "6000 spheres, 1 humans); a world may hold at most 20000")
    sphere = {"center": [0, 0, 1], "radius": 0.5}
    world = world_from_dict({"name": "big", "spawn": spawn, "spheres": [sphere] * MAX_PRIMS}, progress=lambda *_: None)
    assert len(world.spheres) == MAX_PRIMS  # the cap itself is allowed


def record() -> tuple[list[tuple[str, int, int]], Any]:
    calls: list[tuple[str, int, int]] = []

    def progress(stage: str, done: int, total: int) -> None:
        calls.append((stage, done, total))

    return calls, progress


def test_a_large_world_reports_its_progress_and_a_small_one_does_not() -> None:
    calls, progress = record()
    load_world(world_path("Depth-10"), progress=progress)  # the largest shipped world
    assert calls == []
    spheres = [{"center": [0, 0, 1], "radius": 0.5}] * 10_000
    world_from_dict({"name": "big", "spawn": {"x": [0, 1], "y": [0, 1]}, "spheres": spheres}, "big.toml", progress)
    assert {stage for stage, _, _ in calls} == {"big.toml: checking entries"}
    done = [d for _, d, _ in calls]
    assert done[0] == 0 and done[-1] == 10_000 and done == sorted(done) and len(done) > 5


def test_a_large_file_shows_its_parse_on_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "padded.toml"
    big.write_text(HEAD + SPHERE + "#" * (2 << 20) + "\n")  # comments parse fast
    assert len(load_world(big).spheres) == 1
    err = capsys.readouterr().err
    assert "padded.toml: parsing TOML" in err
    load_world(world_path("Env-1"))
    assert capsys.readouterr().err == ""


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})


def test_the_cli_refuses_an_oversized_world_in_one_line(tmp_path: Path) -> None:
    huge = tmp_path / "huge.toml"
    with huge.open("wb") as fh:
        fh.truncate(MAX_BYTES + 1)
    crowded = tmp_path / "crowded.toml"
    crowded.write_text(HEAD + SPHERE * (MAX_PRIMS + 1))
    for world, problem in ((huge, "too large: 8.0 MiB"), (crowded, "too many primitives: 20001 (20001 spheres)")):
        t0 = time.perf_counter()
        proc = run_cli("sim", "view", "--world", str(world), "--out", str(tmp_path / "view"), "--steps", "1",
                       "--poses", "1")
        lines = proc.stderr.splitlines()
        assert proc.returncode == 2, proc.stderr
        assert len(lines) == 1 and lines[0].startswith(f"uav-oa: error: {world}: "), proc.stderr
        assert problem in lines[0]
        assert time.perf_counter() - t0 < 60.0


def test_the_grid_caps_its_cell_lists_for_huge_primitives() -> None:
    """150 boxes of 150 m would list 3.4e6 (cell, box) pairs over 1 m cells: the cells grow instead, and the
    grid still finds exactly what the brute-force caster finds."""
    from flight.camera import CameraModel
    from sim.raycast import build_grid, render_depth, render_depth_bruteforce
    from sim.scene import World, planes_array

    rng = np.random.default_rng(5)
    boxes = [Box((float(x), float(y), 1.0), (150.0, float(rng.uniform(0.2, 150.0)), 2.0), float(rng.uniform(0, 90)))
             for x, y in rng.uniform(0.0, 300.0, (150, 2))]
    prims = compile_primitives(boxes)
    t0 = time.perf_counter()
    grid = build_grid(prims)
    assert time.perf_counter() - t0 < 5.0
    assert grid.cell_items.size <= 1 << 21 and grid.cell_size > 1.0  # sim.grid.MAX_ITEMS
    cam = CameraModel().resized(32, 32)
    planes = planes_array(World("room", floor_z=0.0, ceiling_z=3.0))
    no_people = compile_primitives()
    for x, y, yaw in rng.uniform((0.0, 0.0, -3.0), (300.0, 300.0, 3.0), (6, 3)):
        origin, rot = cam.pose_in_world((x, y, 1.5), 0.0, 0.0, yaw)
        a = render_depth(grid, no_people, planes, origin, rot, cam.ray_directions(), 40.0)
        b = render_depth_bruteforce(prims, no_people, planes, origin, rot, cam.ray_directions(), 40.0)
        assert np.array_equal(a, b)
