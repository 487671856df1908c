"""The command line starts light: ``--help`` and ``sim list`` import none of the heavy libraries, and the help
reads as a manual (plain words, the defaults shown)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "numba", "cv2", "mavsdk", "onnxruntime", "foxglove")

PROBE = """
import contextlib, io, json, sys, time
t0 = time.perf_counter()
from uav_oa.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        code = main(sys.argv[1:])
    except SystemExit as e:
        code = e.code
heavy = [m for m in HEAVY_NAMES if m in sys.modules]
print(json.dumps({"code": code, "heavy": heavy, "s": time.perf_counter() - t0, "out": out.getvalue()}))
""".replace("HEAVY_NAMES", repr(HEAVY))


def _probe(*argv: str) -> dict[str, object]:
    proc = subprocess.run([sys.executable, "-c", PROBE, *argv], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    result: dict[str, object] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.parametrize("argv", [("--help",), ("sim", "list"), ("fly", "--help"), ("eval", "--help"),
                                  ("cosim", "--help"), ("analyze", "--help"), ("demo", "--help"),
                                  ("sitl", "--help"), ("train", "control", "--help")])
def test_help_and_listing_load_no_heavy_library(argv: tuple[str, ...]) -> None:
    t0 = time.perf_counter()
    r = _probe(*argv)
    wall = time.perf_counter() - t0
    print(f"\nuav-oa {' '.join(argv)}: {r['s']:.2f} s in process, {wall:.2f} s with the interpreter")
    assert r["code"] in (0, None), r
    assert r["heavy"] == [], f"uav-oa {' '.join(argv)} imported {r['heavy']}"


def test_the_top_help_says_what_the_tool_does_in_plain_words() -> None:
    out = str(_probe("--help")["out"])
    first = out.split("positional arguments", 1)[0]
    assert "obstacle avoidance" in first.lower() and "drone" in first
    assert not any(mark in first for mark in ("`", "**", ":mod:", "::", "``"))


def test_fly_and_eval_show_their_defaults_and_every_option_has_text() -> None:
    fly = " ".join(str(_probe("fly", "--help")["out"]).split())  # argparse wraps lines anywhere
    for shown in ("default: udpin://0.0.0.0:14540", "default: 60.0", "default: 1.2"):
        assert shown in fly, shown
    ev = str(_probe("eval", "--help")["out"])
    for option in ("--world", "--episodes", "--seed", "--json"):
        block = ev.split(option, 1)[1].split("\n  --", 1)[0]
        assert len(block.strip().split()) > 3, f"eval {option} has no help text: {block!r}"
