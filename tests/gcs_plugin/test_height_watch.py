"""gcs_plugin.height_watch: the altitude hold's source, said once per change; a drifting estimate warned once."""

from __future__ import annotations

from flight.height import HeightSource, HoldHeight
from gcs_plugin.height_watch import HeightWatch


def ranged(h: float, est: float) -> HoldHeight:
    return HoldHeight(h, HeightSource.RANGEFINDER, est, h)


def estimated(est: float) -> HoldHeight:
    return HoldHeight(est, HeightSource.ESTIMATOR, est, None)


def test_sources_are_said_at_each_change_and_a_drift_warned_once() -> None:
    seq = [ranged(1.2, 1.2), ranged(1.2, 1.3), ranged(1.2, 1.9), ranged(1.2, 2.0), estimated(2.0), ranged(1.2, 2.1)]
    events: list[str] = []
    it = iter(seq)
    watch = HeightWatch(lambda _now: next(it), lambda text, _now: events.append(text))
    assert [watch() for _ in seq] == [1.2, 1.2, 1.2, 1.2, 2.0, 1.2]
    assert dict(watch.sources) == {"rangefinder": 5, "estimator": 1}
    assert [e.split(":")[0] for e in events] == ["altitude hold", "the rangefinder reads 1.20 m where PX4 estimates "
                                                 "1.90 m above the take-off point", "altitude hold", "altitude hold"]
    assert "went stale or out of range" in events[2]
    warnings = watch.summary_warnings()
    assert len(warnings) == 1 and "estimate is drifting" in warnings[0]


def test_a_flight_on_the_estimate_alone_is_warned_about() -> None:
    watch = HeightWatch(lambda _now: estimated(1.2))
    watch()
    watch()
    assert dict(watch.sources) == {"estimator": 2}
    assert len(watch.summary_warnings()) == 1 and "no downward rangefinder" in watch.summary_warnings()[0]
    assert HeightWatch(lambda _now: estimated(1.2)).summary_warnings() == []  # no decision, nothing to say
