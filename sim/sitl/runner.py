"""Run a SITL vehicle from the command line: start it, say where to connect, stop cleanly.

:func:`run_sitl` is what ``uav-oa sitl`` calls.  Extra services (the camera streamer, ...) plug in
through ``services``: each is called with the started :class:`SitlVehicle` and may return a
callable that stops it; those run, newest first, before the vehicle stops.

Like PX4 SITL's console, the runner echoes every event the vehicle announces as a STATUSTEXT (armed,
take-off, mode changes, landing, disarm, failsafes, collisions), one line each on ``out``::

    sitl: [  12.34 s] INFO Armed by external command

(``echo_events``; the time is simulated seconds since start), so whoever started the vehicle, a
person or a test, sees what it did without a MAVLink client of their own.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from types import FrameType
from typing import TextIO

from sim.sitl.px4 import Event
from sim.sitl.vehicle import SitlConfig, SitlVehicle

__all__ = ["Service", "connection_help", "event_line", "run_sitl"]

Service = Callable[[SitlVehicle], Callable[[], None] | None]
"""Something started alongside the vehicle; returns its stop function (or None)."""

ECHO_PERIOD_S = 0.2
"""How often the runner checks for new vehicle events (and for the end)."""


def connection_help(vehicle: SitlVehicle) -> list[str]:
    """Where to connect, one line each (the MAVSDK URL first)."""
    cfg = vehicle.config
    ports = vehicle.local_ports
    world = cfg.world if isinstance(cfg.world, str) else getattr(cfg.world, "name", str(cfg.world))
    x, y, yaw = vehicle.start_pose
    lines = [
        f"SITL vehicle up: world {world}, seed {cfg.seed}, speedup {cfg.speedup:g}x, "
        f"start ({x:.2f}, {y:.2f}) yaw {math.degrees(yaw):.0f} deg (ENU)",
        f"  Battery {cfg.battery.cells}S {cfg.battery.capacity_ah:g} Ah; on collision: {cfg.on_collision}",
        f"  MAVSDK (offboard API): udpin://0.0.0.0:{cfg.api_port}"
        f"   (vehicle sends from :{ports.get('api')} to {cfg.remote_host}:{cfg.api_port})",
    ]
    if cfg.gcs_port is not None:
        lines.append(
            f"  Ground station (QGroundControl, MAVProxy): UDP {cfg.gcs_port}"
            f"   (vehicle sends from :{ports.get('gcs')} to {cfg.remote_host}:{cfg.gcs_port})"
        )
    return lines


EVENT_PREFIX = "sitl: ["
"""How every echoed event line starts (see :func:`event_line`)."""


def event_line(event: Event) -> str:
    """One vehicle event as the runner echoes it: ``sitl: [  12.34 s] INFO Armed by external command``."""
    return f"{EVENT_PREFIX}{event.time_s:7.2f} s] {event.severity.name} {event.text}"


def run_sitl(
    config: SitlConfig,
    duration_s: float | None = None,
    services: Sequence[Service] = (),
    out: TextIO | None = None,
    echo_events: bool = True,
) -> int:
    """Run a vehicle until Ctrl-C / SIGTERM or ``duration_s`` wall seconds; 0 on a clean exit.

    Returns 1 when the vehicle cannot start or its thread dies.  Signal handlers are installed
    only when called from the main thread (and restored afterwards).  With ``echo_events`` every
    vehicle event is printed on ``out`` within :data:`ECHO_PERIOD_S` (:func:`event_line`).
    """
    stream = out if out is not None else sys.stdout
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0.0):
        print(f"sitl: duration must be a number of seconds >= 0, got {duration_s!r}", file=sys.stderr)
        return 2
    stop = threading.Event()
    previous: dict[signal.Signals, object] = {}

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    vehicle = SitlVehicle(config)
    stoppers: list[Callable[[], None]] = []
    code = 0
    echoed = 0

    def echo() -> None:
        nonlocal echoed
        if not echo_events:
            return
        events = vehicle.events
        for event in events[echoed:]:
            print(event_line(event), file=stream)
        if len(events) > echoed:
            stream.flush()
        echoed = len(events)

    try:
        try:
            vehicle.start()
        except Exception as err:
            print(f"sitl: could not start the vehicle: {err}", file=sys.stderr)
            return 1
        for service in services:
            stopper = service(vehicle)
            if stopper is not None:
                stoppers.append(stopper)
        for line in connection_help(vehicle):
            print(line, file=stream)
        print("  Ctrl-C stops it." if duration_s is None else f"  Running for {duration_s:g} s.", file=stream)
        stream.flush()
        end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set():
            if end is not None and time.monotonic() >= end:
                break
            echo()
            if not vehicle.running:
                print(f"sitl: vehicle stopped unexpectedly: {vehicle.error!r}", file=sys.stderr)
                code = 1
                break
            wait = ECHO_PERIOD_S if end is None else max(0.0, min(ECHO_PERIOD_S, end - time.monotonic()))
            stop.wait(wait)
    finally:
        for stopper in reversed(stoppers):
            try:
                stopper()
            except Exception as err:  # keep stopping the rest
                print(f"sitl: a service failed to stop: {err}", file=sys.stderr)
        vehicle.stop()
        echo()  # what happened while stopping (a landing failsafe, a disarm)
        for sig, handler in previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
    print(f"sitl: stopped after {vehicle.stats['ticks']} physics steps", file=stream)
    return code
