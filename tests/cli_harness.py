"""Running ``uav-oa sitl`` and ``uav-oa fly`` as a user does, for the CLI tests: processes whose output is
collected by threads, the SITL's echoed events, the ``--json`` summary and the flight's bag read back with
rosbags' AnyReader."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from gcs_plugin import topics
from sim.sitl.runner import EVENT_PREFIX

ROOT = Path(__file__).resolve().parents[1]
CLI = (sys.executable, "-m", "uav_oa.cli")
SITL_UP_S = 60.0
"""Longest wait for the SITL's "Running for" line (imports and numba on a loaded machine)."""
FLY_UP_S = 90.0
"""Longest wait from starting ``uav-oa fly`` to offboard (connect, health, arm, take-off)."""


class Cli:
    """A running ``uav-oa`` process; two threads collect its stdout and stderr (so no pipe ever fills)."""

    def __init__(self, *args: str, env: dict[str, str] | None = None, unset: tuple[str, ...] = ()) -> None:
        """``env`` adds to this process's environment, ``unset`` removes from it."""
        self.args = args
        full_env = {k: v for k, v in os.environ.items() if k not in unset} | {"PYTHONUNBUFFERED": "1"} | (env or {})
        self.proc = subprocess.Popen([*CLI, *args], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=full_env)
        self.out: list[tuple[float, str]] = []
        self.err: list[tuple[float, str]] = []
        self._cond = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=(stream, lines), daemon=True)
                         for stream, lines in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for reader in self._readers:
            reader.start()

    def _read(self, stream: Any, lines: list[tuple[float, str]]) -> None:
        for line in stream:
            with self._cond:
                lines.append((time.monotonic(), line.rstrip("\n")))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def lines(self, stream: str = "out") -> list[str]:
        """The lines of ``stream`` (out/err) so far."""
        with self._cond:
            return [line for _, line in (self.out if stream == "out" else self.err)]

    @property
    def stdout(self) -> str:
        return "\n".join(self.lines("out"))

    @property
    def stderr(self) -> str:
        return "\n".join(self.lines("err"))

    def describe(self) -> str:
        """The command, its exit status and the last 40 lines of each output (for assertion messages)."""

        def tail(text: str) -> str:
            return "\n".join(text.splitlines()[-40:])

        return (f"$ uav-oa {' '.join(self.args)}  (rc {self.proc.poll()})\n--- stdout:\n{tail(self.stdout)}\n"
                f"--- stderr:\n{tail(self.stderr)}")

    def wait_for(self, pattern: str, timeout_s: float, stream: str = "out") -> tuple[float, str]:
        """(time, line) of the first line of ``stream`` (out/err) matching the regex; fails on timeout or exit."""
        lines = self.out if stream == "out" else self.err
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for t, line in lines:
                    if regex.search(line):
                        return t, line
                if self.proc.poll() is not None and not any(r.is_alive() for r in self._readers):
                    raise AssertionError(f"exited before printing /{pattern}/:\n{self.describe()}")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise AssertionError(f"no /{pattern}/ within {timeout_s:g} s:\n{self.describe()}")
                self._cond.wait(min(remaining, 0.5))

    def finish(self, timeout_s: float) -> int:
        """Wait for the exit (fails after ``timeout_s``) and for the last output line."""
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"still running after {timeout_s:g} s:\n{self.describe()}") from None
        for reader in self._readers:
            reader.join(timeout=5.0)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        for reader in self._readers:
            reader.join(timeout=5.0)


def sitl_events(sitl: Cli) -> list[str]:
    """The vehicle events the SITL echoed so far (text after the time and severity), oldest first."""
    lines = [line for line in sitl.lines("out") if line.startswith(EVENT_PREFIX)]
    return [line.split("] ", 1)[1].split(" ", 1)[1] for line in lines]


def index_of(events: list[str], text: str, start: int = 0) -> int:
    """Index of the first event at or after ``start`` containing ``text`` (case-insensitive), or -1."""
    for i in range(start, len(events)):
        if text.lower() in events[i].lower():
            return i
    return -1


@contextmanager
def sitl(api_port: int, *video: str, first_frame: str | Path, world: str = "Env-1",
         local_port: int = 0) -> Iterator[Cli]:
    """``uav-oa sitl`` on its own API ports (remote ``api_port``, local ``local_port``, by default any free one)
    with the given video options, up, announced and streaming.

    ``first_frame`` is one of its streams: the first frame is awaited (and the receiver closed again), so a
    cold numba cache (the renderer compiles on first use, ~10 s) does not eat the plugin's video timeout.
    """
    from gcs_plugin.video import FrameSource

    proc = Cli("sitl", "--world", world, "--api-port", str(api_port), "--api-local-port", str(local_port),
               "--gcs-port", "0", "--duration", "300", *video)
    try:
        proc.wait_for(r"Running for", SITL_UP_S)
        with FrameSource(first_frame, open_timeout_s=SITL_UP_S) as probe:
            probe.wait_next(None, timeout_s=SITL_UP_S)
        yield proc
    finally:
        proc.kill()  # SIGKILL: ffmpeg children die with it (PR_SET_PDEATHSIG)


def true_depth_video(port: int) -> tuple[str, ...]:
    """SITL options: only the true-depth stream, small and 20 fps (cheap on a loaded machine)."""
    return ("--rtp-port", "0", "--jpeg-url", "", "--depth-url", f"depth+udp://127.0.0.1:{port}",
            "--camera-width", "160", "--camera-height", "120", "--fps", "20")


def fly(api_port: int, *args: str, bag: Path | None = None, env: dict[str, str] | None = None) -> Cli:
    extra = ("--bag", str(bag)) if bag is not None else ("--no-bag",)
    return Cli("fly", "--url", f"udpin://0.0.0.0:{api_port}", *args, *extra, "--json", env=env)


def fly_true_depth(api_port: int, video_port: int, duration_s: float, bag: Path | None) -> Cli:
    return fly(api_port, "--depth-source", "true", "--depth-url", f"depth+udp://127.0.0.1:{video_port}",
               "--policy", "straight", "--duration", f"{duration_s:g}", bag=bag)


def refused_with_one_error(args: tuple[str, ...], message: str, timeout_s: float = 60.0) -> tuple[str, str]:
    """Run ``uav-oa ARGS`` to its end and check the refusal a user must see: exit 2, exactly one ``uav-oa: error:``
    line matching ``message``, no traceback. Returns (that line, the whole stderr)."""
    proc = Cli(*args)
    try:
        rc = proc.finish(timeout_s=timeout_s)
    finally:
        proc.kill()
    err = proc.stderr
    assert rc == 2, proc.describe()
    error_lines = [line for line in err.splitlines() if line.startswith("uav-oa: error: ")]
    assert len(error_lines) == 1 and re.search(message, error_lines[0]), proc.describe()
    assert "Traceback" not in err, proc.describe()
    return error_lines[0], err


def summary_of(proc: Cli) -> dict[str, Any]:
    """The ``--json`` summary: the last stdout line, one JSON object."""
    lines = proc.stdout.strip().splitlines()
    assert lines, proc.describe()
    result = json.loads(lines[-1])
    assert isinstance(result, dict)
    return result


def read_bag(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of the bag folder by topic: (log time ns, message), in log-time order."""
    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([path]) as reader:
        for conn, ts, raw in reader.messages():
            out.setdefault(conn.topic, []).append((ts, reader.deserialize(raw, conn.msgtype)))
    return out


def bag_topics(path: Path) -> set[str]:
    with AnyReader([path]) as reader:
        return {c.topic for c in reader.connections}


def events_of(msgs: dict[str, list[tuple[int, Any]]]) -> list[tuple[int, str, str]]:
    """(log time, kind, message) of every event in the bag."""
    out = []
    for ts, msg in msgs.get(topics.EVENTS.name, []):
        for status in msg.status:
            kind = next((kv.value for kv in status.values if kv.key == "kind"), "")
            out.append((ts, kind, status.message))
    return out


def is_zero(twist_stamped: Any) -> bool:
    t = twist_stamped.twist
    return all(v == 0.0 for v in (t.linear.x, t.linear.y, t.linear.z, t.angular.z))
