"""The suite's two workers (``conftest``): the e2e flights one after another, a module marked ``alone`` with no
other module beside it, the rest two at a time. Real pytest-xdist workers on small modules that log when each
test ran."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

MODULE = """
import json, os, time
import pytest
{mark}

def test_runs_a_while():
    start = time.monotonic()
    time.sleep(1.5)
    with open(os.environ["SPANS"], "a") as f:
        f.write(json.dumps({{"module": "{name}", "start": start, "end": time.monotonic()}}) + "\\n")
"""


def _spans(tmp_path: Path, modules: dict[str, bool]) -> dict[str, tuple[float, float]]:
    """Run ``modules`` (name -> marked alone; ``e2e_*`` under ``e2e/``) on two workers with the suite's conftest;
    each test's time span."""
    shutil.copy(HERE / "conftest.py", tmp_path / "conftest.py")
    (tmp_path / "e2e").mkdir()
    for name, alone in modules.items():
        mark = "pytestmark = pytest.mark.alone" if alone else ""
        (tmp_path / f"test_{name}.py".replace("test_e2e_", "e2e/test_")).write_text(MODULE.format(mark=mark, name=name))
    spans = tmp_path / "spans.jsonl"
    env = os.environ | {"SPANS": str(spans), "TMPDIR": str(tmp_path)}  # locks of their own, not this suite's
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2",
                           "--dist", "loadgroup", "-W", "ignore::pytest.PytestUnknownMarkWarning", str(tmp_path)],
                          capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    rows = [json.loads(line) for line in spans.read_text().splitlines()]
    return {r["module"]: (r["start"], r["end"]) for r in rows}


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def test_modules_run_two_at_a_time(tmp_path: Path) -> None:
    spans = _spans(tmp_path, {"first": False, "second": False})
    assert _overlap(spans["first"], spans["second"]), spans


def test_a_module_marked_alone_overlaps_no_other(tmp_path: Path) -> None:
    spans = _spans(tmp_path, {"a": False, "b": False, "c": False, "flight": True})
    assert len(spans) == 4, spans
    others = [spans[m] for m in ("a", "b", "c")]
    assert not any(_overlap(spans["flight"], o) for o in others), spans


def test_the_e2e_flights_run_one_after_another(tmp_path: Path) -> None:
    spans = _spans(tmp_path, {"e2e_one": False, "e2e_two": False, "unit": False})
    assert not _overlap(spans["e2e_one"], spans["e2e_two"]), spans
    assert _overlap(spans["unit"], spans["e2e_one"]) or _overlap(spans["unit"], spans["e2e_two"]), spans
