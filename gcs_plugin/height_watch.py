"""The altitude hold's height for the decision thread, and what the pilot should hear about it.

:mod:`flight.height` picks the height (a fresh downward rangefinder, else PX4's estimate); this says which
one it follows, once at the first decision and again at every change, and warns once per flight when the
two disagree by more than :data:`flight.height.DISAGREE_M` (the estimate is drifting: a vehicle without a
rangefinder would be flying on it).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable

from flight.height import DISAGREE_M, HeightSource, HoldHeight

log = logging.getLogger(__name__)

NO_RANGEFINDER_WARNING = ("no downward rangefinder: the altitude hold follows PX4's estimated height, which drifted "
                          "0.9 m within 5 s on PX4 SIH (docs/px4.md); fly with a rangefinder where you can")


class HeightWatch:
    """Call it for the height (m above the floor) at each decision; ``sources`` counts the decisions per source."""

    def __init__(self, read: Callable[[float], HoldHeight], event: Callable[[str, float], None] | None = None) -> None:
        self._read = read
        self._event = event
        self._lock = threading.Lock()
        self.sources: Counter[str] = Counter()
        self.warnings: list[str] = []
        self._source: HeightSource | None = None
        self._warned_disagreement = False

    def __call__(self) -> float:
        now = time.monotonic()
        held = self._read(now)
        with self._lock:
            self.sources[held.source.value] += 1
            messages = self._news(held)
        for level, message in messages:
            log.log(level, "fly: %s", message)
            if self._event is not None:
                self._event(message, now)
        return held.height_m

    def _news(self, held: HoldHeight) -> list[tuple[int, str]]:
        out: list[tuple[int, str]] = []
        if held.source is not self._source:
            if held.source is HeightSource.RANGEFINDER:
                out.append((logging.INFO, f"altitude hold: the downward rangefinder ({held.height_m:.2f} m; "
                                          f"estimate {held.estimate_m:.2f} m)"))
            else:
                why = "no rangefinder reading" if self._source is None else "the rangefinder went stale or out of range"
                out.append((logging.WARNING, f"altitude hold: PX4's estimated height ({held.estimate_m:.2f} m): {why}"))
            self._source = held.source
        gap = held.disagreement_m
        if gap is not None and gap > DISAGREE_M and not self._warned_disagreement:
            self._warned_disagreement = True
            text = (f"the rangefinder reads {held.range_m:.2f} m where PX4 estimates {held.estimate_m:.2f} m above "
                    f"the take-off point: the estimate is drifting; the hold follows the rangefinder")
            self.warnings.append(text)
            out.append((logging.WARNING, text))
        return out

    def summary_warnings(self) -> list[str]:
        """The warnings for the flight's summary: a disagreement seen, or a flight held by the estimate alone."""
        with self._lock:
            out = list(self.warnings)
            if self.sources and not self.sources.get(HeightSource.RANGEFINDER.value):
                out.append(NO_RANGEFINDER_WARNING)
            return out
