"""``uav-oa demo`` as a user runs it: a real process that starts a real SITL child, flies it through
MAVSDK on the JPEG camera with the depth network and a DARQN of the shipped shape, lands and reports.

The DARQN here is untrained (the shipped one comes later): the point is the plumbing, not the flying.
Each flight is a few seconds; the processes are checked by pid, never by name.
"""

from __future__ import annotations

import json
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import free_udp_ports
from processes import alive

from gcs_plugin import topics
from uav_oa.demo import DEMO_WORLD

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def darqn_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A DARQN exported exactly as a shipped one is (fp16 policy file), untrained."""
    from models.control.networks import default_config, make_network
    from models.control.trainer import export_policy

    path = tmp_path_factory.mktemp("weights") / "darqn.pt"
    export_policy(make_network("darqn", default_config("darqn")), path, half=True)
    return path


def _demo_cmd(out: Path, api_port: int, video_port: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "uav_oa.cli", "demo", "--out", str(out), "--api-port", str(api_port),
            "--video-port", str(video_port), *extra]


def _descendants(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    children = [int(p) for p in out.split()]
    return children + [g for c in children for g in _descendants(c)]


def _sitl_pid(stderr_text: str) -> int:
    found = re.search(r"SITL up \(pid (\d+)\)", stderr_text)
    assert found, stderr_text[-3000:]
    return int(found.group(1))


def _wait_gone(pids: list[int], timeout_s: float = 10.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if alive(p)]


class _Lines:
    """Reads a pipe on a thread so a test can wait for a line with a timeout."""

    def __init__(self, stream: object) -> None:
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            self.lines.append(line)
            self._q.put(line)
        self._q.put(None)

    def wait_for(self, text: str, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        if any(text in ln for ln in self.lines):
            return True
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            if line is None:
                return False
            if text in line:
                return True
        return False

    @property
    def text(self) -> str:
        return "".join(self.lines)


@pytest.fixture
def running_demo(tmp_path: Path, darqn_checkpoint: Path) -> Iterator[tuple[subprocess.Popen[str], _Lines, _Lines]]:
    """``uav-oa demo`` for 60 s on free ports, its stdout and stderr read on threads; killed at the end."""
    api, video = free_udp_ports(2)
    cmd = _demo_cmd(tmp_path / "out", api, video, "--duration", "60", "--checkpoint", str(darqn_checkpoint))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out, err = _Lines(proc.stdout), _Lines(proc.stderr)
    try:
        yield proc, out, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_demo_flies_lands_and_reports(tmp_path: Path, darqn_checkpoint: Path) -> None:
    out, view = tmp_path / "out", tmp_path / "view"
    api, video = free_udp_ports(2)
    done = subprocess.run(
        _demo_cmd(out, api, video, "--json", "--duration", "6", "--checkpoint", str(darqn_checkpoint),
                  "--view", str(view)),
        capture_output=True, text=True, timeout=240,
    )
    assert done.returncode == 0, done.stderr[-4000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    for key in ("steps", "collisions", "distance_m", "energy_wh_per_m", "latency_ms_p50", "latency_ms_p99", "bag",
                "trajectory_png", "world", "policy", "end_reason"):
        assert key in summary, key
    assert summary["steps"] >= 10 and summary["policy"] == "darqn" and summary["world"] == DEMO_WORLD
    assert summary["end_reason"]  # "duration" unless a loaded machine starved perception into a failsafe
    assert summary["latency_ms_p99"] is not None and summary["latency_ms_p99"] > 0
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(summary["bag"])]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in (topics.ODOMETRY, topics.ACTION, topics.Q_VALUES, topics.ATTENTION, topics.CAMERA):
        assert counts.get(topic.name, 0) > 0, (topic.name, counts)
    png = Path(summary["trajectory_png"])
    assert png.parent == out and png.read_bytes()[:8] == PNG_MAGIC
    snaps = sorted(view.glob("view_*.png"))
    assert len(snaps) >= 2 and snaps[0].name == "view_00001.png"
    assert all(p.read_bytes()[:8] == PNG_MAGIC for p in snaps)
    assert "perception" in done.stderr and "battery" in done.stderr  # the plain status line (not a TTY)
    assert not alive(_sitl_pid(done.stderr)), "the SITL child ends with the demo"


def test_missing_shipped_weights_fail_before_anything_starts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Exports without the policy's network, exports without a manifest and (``--backend torch``) a missing ``.pt``:
    each one error line that says how to get the file or what to fly meanwhile, and nothing started."""
    import gcs_plugin.network_files as network_files
    import uav_oa.demo as demo
    from models.exported.manifest import MANIFEST_NAME
    from models.shipped import EXPORTS_DIR
    from uav_oa.cli import main

    def no_child(*_a: object, **_k: object) -> None:
        raise AssertionError("a child process was started")

    shipped = tmp_path / "shipped"
    shutil.copytree(EXPORTS_DIR, shipped, ignore=shutil.ignore_patterns("*.pt", "*.md", "darqn.onnx"))
    manifest = json.loads((shipped / MANIFEST_NAME).read_text())
    del manifest["networks"]["darqn"]
    (shipped / MANIFEST_NAME).write_text(json.dumps(manifest))
    monkeypatch.setattr(network_files, "EXPORTS_DIR", shipped)
    monkeypatch.setattr(demo, "shipped_weights", lambda name: tmp_path / "no-weights" / f"{name}.pt")
    monkeypatch.setattr(demo, "SitlChild", no_child)
    out = tmp_path / "out"
    cases = {
        (): (f"policy 'darqn' has no exported network in {shipped}", "uav-oa export onnx", "--policy straight",
             "--checkpoint"),
        ("--backend", "torch"): (str(tmp_path / "no-weights" / "darqn.pt"), "uav-oa train control --algo darqn",
                                 "--policy straight", "--checkpoint"),
    }
    for extra, needed in cases.items():
        rc = main(["demo", "--policy", "darqn", "--out", str(out), *extra])
        err = capsys.readouterr().err
        assert rc == 2, err
        lines = [ln for ln in err.splitlines() if ln.startswith("uav-oa: error:")]
        assert len(lines) == 1 and "Traceback" not in err
        for text in needed:
            assert text in lines[0], (text, lines[0])
    monkeypatch.setattr(network_files, "EXPORTS_DIR", tmp_path / "empty")
    assert main(["demo", "--policy", "straight", "--out", str(out)]) == 2
    assert "no manifest.json" in capsys.readouterr().err  # the depth network flies from the exports too
    assert not out.exists(), "nothing is created before the checks pass"


def test_bad_checkpoint_and_world_are_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from uav_oa.cli import main

    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    assert main(["demo", "--checkpoint", str(junk), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "junk.pt" in err and "Traceback" not in err
    assert main(["demo", "--policy", "straight", "--world", "Env-9", "--out", str(tmp_path / "b")]) == 2
    assert "Env-9" in capsys.readouterr().err
    assert main(["demo", "--policy", "straight", "--duration", "0"]) == 2
    assert "--duration" in capsys.readouterr().err


def test_sigkill_of_the_demo_takes_the_sitl_along(
    running_demo: tuple[subprocess.Popen[str], _Lines, _Lines],
) -> None:
    proc, _out, err = running_demo
    assert err.wait_for("offboard; avoiding", 180), err.text[-3000:]
    sitl = _sitl_pid(err.text)
    family = [sitl, *_descendants(sitl)]
    assert alive(sitl)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert _wait_gone(family) == [], "the SITL (and anything it started) must die with the demo"


def test_sigint_lands_then_exits(running_demo: tuple[subprocess.Popen[str], _Lines, _Lines]) -> None:
    proc, out, err = running_demo
    assert err.wait_for("offboard; avoiding", 180), err.text[-3000:]
    sitl = _sitl_pid(err.text)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=90) == 0, err.text[-3000:]
    out.wait_for("end reason", 5)
    assert "end reason:  operator stop" in out.text, out.text
    assert "landed and disarmed" in err.text
    assert _wait_gone([sitl]) == []


def test_sitl_child_that_dies_or_hangs_is_a_clear_error() -> None:
    from gcs_plugin.errors import PluginError
    from uav_oa.sitl_child import SitlChild

    dies = [sys.executable, "-c", "import sys; print('no world here', file=sys.stderr); sys.exit(3)"]
    with pytest.raises(PluginError, match=r"exited with status 3.*no world here"):
        SitlChild(dies, ready_timeout_s=30).start()
    hangs = SitlChild([sys.executable, "-c", "import time; print('starting', flush=True); time.sleep(60)"],
                      ready_timeout_s=1.0)
    with pytest.raises(PluginError, match=r"did not come up within 1 s.*starting"):
        hangs.start()
    assert hangs.pid is not None and not alive(hangs.pid), "a child that never came up is stopped"
