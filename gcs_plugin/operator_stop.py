"""How an operator stops a flight from outside the process: SIGINT/SIGTERM, and the stop file's default place.

Apart from :mod:`gcs_plugin.fly` because a front end (``uav-oa fly``, the demo) installs the handlers around
:func:`gcs_plugin.fly.run_flight`; they only set the flight's stop event, and the flight lands on its own.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def install_signal_stop(stop: threading.Event) -> Callable[[], None]:
    """SIGINT/SIGTERM set ``stop`` (a safe landing follows); returns a function restoring the handlers."""
    previous: dict[int, Any] = {}

    def handler(signum: int, _frame: object) -> None:
        log.warning("signal %s: stopping the flight (land)", signum)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)

    def restore() -> None:
        for sig, h in previous.items():
            signal.signal(sig, h)

    return restore


def stop_file_default() -> Path:
    """Where an operator can drop a file to stop the flight (``uav-oa fly --stop-file``)."""
    return Path(os.environ.get("TMPDIR", "/tmp")) / "uav-oa.stop"
