"""``uav-oa sitl`` as a child process: started, waited for until it says it is up, always ended.

``uav-oa demo`` flies against a SITL in a separate process, the way a user would run the two, so
the plugin cannot lean on anything in-process. The child runs the same code as this process (its
``PYTHONPATH`` starts with this package's root), in its own session (a terminal's Ctrl-C reaches
only the parent, which lands first and then stops it) and with ``PR_SET_PDEATHSIG`` (a parent killed
with SIGKILL takes the child, and with it the child's ffmpeg, along).
"""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from gcs_plugin.errors import PluginError
from sim.child_process import parent_death_preexec

log = logging.getLogger(__name__)

DEMO_PARAMS = (("COM_RCL_EXCEPT", 4), ("NAV_DLL_ACT", 3), ("COM_OBL_RC_ACT", 5))
"""What the demo's SITL is set to on its command line, as a user sets a real PX4 (docs/px4.md): offboard without
RC, land on data-link loss, hold on offboard loss. The vehicle itself starts at PX4's defaults."""

READY_MARKERS = ("Running for", "Ctrl-C stops it")
"""The last line ``uav-oa sitl`` prints once vehicle and camera are up (see :mod:`sim.sitl.runner`)."""


def sitl_command(
    world: str, seed: int, api_port: int, video_port: int, duration_s: float | None = None,
) -> list[str]:
    """The argument list of a loopback-only SITL: MAVSDK link to ``api_port``, JPEG/UDP camera to
    ``video_port``, no ground-station link, no RTP (so no ffmpeg), any free local ports."""
    cmd = [
        sys.executable, "-m", "uav_oa.cli", "sitl", "--world", world, "--seed", str(seed),
        "--api-port", str(api_port), "--api-local-port", "0", "--bind-host", "127.0.0.1", "--gcs-port", "0",
        "--rtp-port", "0", "--jpeg-url", f"jpeg+udp://127.0.0.1:{video_port}",
    ]
    for name, value in DEMO_PARAMS:
        cmd += ["--param", f"{name}={value}"]
    if duration_s is not None:
        cmd += ["--duration", f"{duration_s:g}"]
    return cmd


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class SitlChild:
    """A context manager: ``with SitlChild(cmd).start() as sitl: ...`` (``start`` waits until ready)."""

    def __init__(self, command: Sequence[str], ready_timeout_s: float = 120.0,
                 stop: threading.Event | None = None) -> None:
        self.command = list(command)
        self.ready_timeout_s = ready_timeout_s
        self.stop_event = stop
        self.proc: subprocess.Popen[str] | None = None
        self.lines: collections.deque[str] = collections.deque(maxlen=200)
        """The child's stdout lines (newest 200)."""
        self._stderr: collections.deque[str] = collections.deque(maxlen=40)
        self._ready_lines: queue.Queue[str | None] = queue.Queue()
        self._threads: list[threading.Thread] = []

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def stderr_tail(self, n: int = 12) -> str:
        """The child's last stderr lines, joined (for error messages)."""
        time.sleep(0.1)  # let the reader thread catch the last lines
        return " | ".join(list(self._stderr)[-n:]) or "(nothing on stderr)"

    def start(self) -> SitlChild:
        """Spawn the child (call from the main thread: the death signal follows the forking thread) and
        wait for its ready line; PluginError with its stderr tail if it dies or takes too long."""
        try:
            self.proc = subprocess.Popen(
                self.command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                bufsize=1, env=_child_env(), preexec_fn=parent_death_preexec(), start_new_session=True,
                close_fds=True,
            )
        except OSError as err:
            raise PluginError(f"cannot start the SITL ({' '.join(self.command[:4])} ...): {err}") from err
        self._threads = [
            threading.Thread(target=self._read_stdout, args=(self.proc.stdout,), name="sitl-stdout", daemon=True),
            threading.Thread(target=self._read_stderr, args=(self.proc.stderr,), name="sitl-stderr", daemon=True),
        ]
        for t in self._threads:
            t.start()
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise
        return self

    def _wait_ready(self) -> None:
        proc = self.proc
        if proc is None:
            raise PluginError("the SITL child was not started")
        deadline = time.monotonic() + self.ready_timeout_s
        while True:
            if self.stop_event is not None and self.stop_event.is_set():
                raise KeyboardInterrupt("stopped while the SITL was starting")
            try:
                line = self._ready_lines.get(timeout=0.2)
            except queue.Empty:
                line = ""
            if line is None or proc.poll() is not None:
                rc = proc.wait()
                raise PluginError(f"the SITL exited with status {rc} before it was up: {self.stderr_tail()}")
            if any(m in line for m in READY_MARKERS):
                return
            if time.monotonic() > deadline:
                raise PluginError(f"the SITL did not come up within {self.ready_timeout_s:g} s "
                                  f"(stdout: {' | '.join(list(self.lines)[-5:]) or 'nothing'}): {self.stderr_tail()}")

    def _read_stdout(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        with contextlib.suppress(OSError, ValueError):
            for raw in stream:
                line = raw.rstrip()
                self.lines.append(line)
                self._ready_lines.put(line)
                log.debug("sitl: %s", line)
        self._ready_lines.put(None)

    def _read_stderr(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        with contextlib.suppress(OSError, ValueError):
            for raw in stream:
                self._stderr.append(raw.rstrip())

    def stop(self, timeout_s: float = 15.0) -> int | None:
        """SIGTERM (the SITL closes its sockets), then SIGKILL after ``timeout_s``; reaped. Idempotent."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("the SITL did not stop within %g s of SIGTERM: killing it", timeout_s)
                proc.kill()
                proc.wait()
        for t in self._threads:
            t.join(timeout=2.0)
        return proc.returncode

    def __enter__(self) -> SitlChild:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()
