"""The supervisor thread: :class:`flight.safety.Supervisor` wired to the pipeline and the link.

It runs on its own thread at ``rate_hz`` (default 50 Hz), independent of the asyncio loop and of the
decision thread, so a hover is commanded within one period (+ a MAVSDK send) of a deadline being
missed even when either of them is frozen. When the decision latches LAND or RTL the thread also
asks the vehicle itself (blocking MAVSDK calls from this thread), so nothing depends on the loop.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from flight.periodic import run_periodic
from flight.safety import Decision, Supervisor, SupervisorConfig, SupervisorInputs, Transition
from gcs_plugin.worker import Worker

log = logging.getLogger(__name__)

InputsFn = Callable[[float], SupervisorInputs]


class SupervisorThread(Worker):
    """Evaluates the supervisor at a fixed rate and applies its decision."""

    thread_name = "supervisor"

    def __init__(
        self,
        inputs_fn: InputsFn,
        apply: Callable[[Decision], None],
        on_latch: Callable[[Decision, str], None],
        config: SupervisorConfig | None = None,
        rate_hz: float = 50.0,
        on_transition: Callable[[Transition], None] | None = None,
    ) -> None:
        """``apply(decision)`` every tick (the command gate); ``on_latch(decision, reason)`` once on
        LAND/RTL (land or RTL the vehicle from this thread)."""
        self.supervisor = Supervisor(config)
        self._inputs_fn = inputs_fn
        self._apply = apply
        self._on_latch = on_latch
        self._on_transition = on_transition
        self._period = 1.0 / rate_hz
        super().__init__()
        self._latched = False
        self.latched = threading.Event()
        """Set once the decision is LAND or RTL."""

    @property
    def decision(self) -> Decision:
        return self.supervisor.decision

    @property
    def transitions(self) -> list[Transition]:
        return self.supervisor.transitions

    def tick(self, now: float | None = None) -> Decision:
        """One evaluation (the thread calls this; tests may too)."""
        t = time.monotonic() if now is None else now
        n_before = len(self.supervisor.transitions)
        decision = self.supervisor.update(self._inputs_fn(t))
        self._apply(decision)
        for tr in self.supervisor.transitions[n_before:]:
            expected = tr.reason.endswith(" yet")  # the start-up hover until the first frame and command
            (log.info if expected else log.warning)("supervisor: %s -> %s: %s", tr.previous.value,
                                                     tr.decision.value, tr.reason)
            if self._on_transition is not None:
                self._on_transition(tr)
        if decision.latched and not self._latched:
            self._latched = True
            self.latched.set()
            try:
                self._on_latch(decision, self.supervisor.reason)
            except Exception as err:
                log.error("supervisor: could not %s: %s", decision.value, err)
        return decision

    def _loop(self) -> None:
        run_periodic(self.tick, self._period, self._stop,
                     on_error=lambda err: log.error("supervisor tick failed: %s", err))  # never let the watchdog die
