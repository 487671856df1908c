"""The ``uav-oa`` command line: JSON contract, PNG outputs, clear errors for user mistakes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from uav_oa.cli import main


def test_sim_view_writes_pngs_and_one_json_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "view"
    rc = main(["sim", "view", "--world", "Env-5", "--out", str(out), "--steps", "40", "--poses", "3", "--json"])
    assert rc == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary["world"] == "Env-5" and summary["primitives"] >= 50
    names = {Path(f).name for f in summary["files"]}
    assert "map.png" in names and "cameras.png" in names
    assert len([n for n in names if n.endswith("_rgb.png")]) == 3
    for f in summary["files"]:
        data = Path(f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000


def test_unknown_world_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["sim", "view", "--world", "Env-9", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "Env-9" in err and "Traceback" not in err


def test_malformed_world_file_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[spawn]\nx = [0, 1]\ny = [0, 1]\n[[boxes]]\ncenter = [0, 0]\nsize = [1, 1, 1]\n')
    rc = main(["sim", "view", "--world", str(bad), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "bad.toml" in err and "boxes[0]" in err and "center" in err


def test_bad_option_value(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "view", "--steps", "0"]) == 2
    assert "--steps" in capsys.readouterr().err


def test_sim_list_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "list", "--json"]) == 0
    worlds = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["worlds"]
    assert "Env-6" in worlds and "Train-12" in worlds and "Hallway" in worlds


def test_bench_sim_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "sim", "--steps", "60", "--worlds", "Env-1", "--no-pin", "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("steps_per_s", "real_time_factor", "render_ms", "physics_ms", "primitives"):
        assert key in result
    assert result["primitives"]["Env-1"] >= 50
    assert result["steps_per_s"] > 0 and result["worlds"]["Env-1"]["render_speedup"] > 0
