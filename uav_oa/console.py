"""What a person running ``uav-oa fly`` or ``uav-oa demo`` sees: logs and the live status line on
stderr, and the ``--view`` snapshots; the flight gets them as :class:`gcs_plugin.fly.FlightHooks`.

One place sets this up so the two commands look the same, and so the status line and the log
records share stderr without tearing each other (:class:`gcs_plugin.status_line.StatusLogHandler`).
MAVSDK's native library prints its own log lines straight to stderr, which would tear the line too,
so they are routed into Python logging (logger ``mavsdk``; its debug chatter stays below INFO).
"""

from __future__ import annotations

import logging
import sys
import threading
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, TextIO

from gcs_plugin.fly import FlightHooks
from gcs_plugin.status_line import StatusFields, StatusLogHandler, StatusPrinter
from gcs_plugin.view_snapshots import SnapshotWriter

if TYPE_CHECKING:
    from gcs_plugin.pipeline import DecisionRecord

LOG_FORMAT = "%(asctime)s %(levelname)s %(message)s"
_MAVSDK_LEVELS = (logging.DEBUG, logging.INFO, logging.WARNING, logging.ERROR)
"""Python levels of MAVSDK's DEBUG, INFO, WARN, ERROR."""


def _route_mavsdk_logs() -> bool:
    """MAVSDK's log lines into the ``mavsdk`` logger instead of raw stderr; False without MAVSDK."""
    try:  # deferred: the ImportError is the probe for a MAVSDK build without log callbacks
        from mavsdk import log_subscribe
    except ImportError:
        return False
    mavsdk_log = logging.getLogger("mavsdk")

    def forward(level: int, message: str, file: str | None, line: int) -> bool:
        py_level = _MAVSDK_LEVELS[int(level)] if 0 <= int(level) < len(_MAVSDK_LEVELS) else logging.INFO
        mavsdk_log.log(py_level, "mavsdk: %s", message)
        return True  # handled: MAVSDK does not print it itself

    log_subscribe(forward)
    return True


def _unroute_mavsdk_logs() -> None:
    try:  # deferred: the ImportError is the probe for a MAVSDK build without log callbacks
        from mavsdk import log_unsubscribe
    except ImportError:
        return
    log_unsubscribe()


class FlightConsole:
    """A context manager: ``with FlightConsole(status=True, view_dir=None) as console: console.hooks(stop)``."""

    def __init__(self, status: bool = True, view_dir: Path | None = None, stream: TextIO | None = None) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.printer = StatusPrinter(self.stream) if status else None
        self.view = SnapshotWriter(view_dir) if view_dir is not None else None
        self._handler: logging.Handler | None = None
        self._previous_level: int | None = None
        self._mavsdk_routed = False

    def __enter__(self) -> FlightConsole:
        handler: logging.Handler = (StatusLogHandler(self.stream, self.printer) if self.printer is not None
                                    else logging.StreamHandler(self.stream))
        handler.setFormatter(logging.Formatter(LOG_FORMAT))
        root = logging.getLogger()
        self._previous_level = root.level
        root.addHandler(handler)
        root.setLevel(logging.INFO)
        self._handler = handler
        self._mavsdk_routed = _route_mavsdk_logs()
        if self.view is not None:
            try:
                self.view.start()
            except BaseException:
                self._restore_logging()
                raise
        return self

    def hooks(self, stop: threading.Event) -> FlightHooks:
        """The flight's hooks: ``stop`` (the operator stop), the status line and the snapshots."""
        printer, view = self.printer, self.view
        hooks = FlightHooks(stop=stop)
        if printer is not None:

            def progress(fields: StatusFields) -> None:
                printer.update(fields)

            hooks.on_progress = progress
        if view is not None:

            def decision(record: DecisionRecord) -> None:
                view.offer(record)

            hooks.on_decision = decision
        return hooks

    def _restore_logging(self) -> None:
        if self._mavsdk_routed:
            _unroute_mavsdk_logs()
            self._mavsdk_routed = False
        if self._handler is not None:
            root = logging.getLogger()
            root.removeHandler(self._handler)
            if self._previous_level is not None:
                root.setLevel(self._previous_level)
            self._handler = None

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.view is not None:
            self.view.close()
        if self.printer is not None:
            self.printer.finish()
        self._restore_logging()
