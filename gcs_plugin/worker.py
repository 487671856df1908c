"""One background thread per object: the perception, decision and supervisor loops share start/stop."""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod
from typing import Self


class Worker(ABC):
    """Runs :meth:`_loop` on a daemon thread; :meth:`_loop` returns once ``self._stop`` is set."""

    thread_name = "worker"

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Self:
        self._thread = threading.Thread(target=self._loop, name=self.thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Ask the loop to end and wait up to 2 s (a hung loop is a daemon and cannot block the exit)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    @abstractmethod
    def _loop(self) -> None:
        """The thread's body: run until ``self._stop`` is set."""
