"""The supervisor's decisions: hover on stale frames or slow inference, land if it lasts, latches."""

from __future__ import annotations

import pytest

from flight.errors import ConfigError
from flight.safety import Decision, Supervisor, SupervisorConfig, SupervisorInputs


def fresh(now: float, **kw: object) -> SupervisorInputs:
    return SupervisorInputs(now=now, last_frame_time=now - 0.03, last_command_time=now - 0.05,
                            flight_start_time=0.0, **kw)  # type: ignore[arg-type]


def test_fresh_inputs_fly() -> None:
    sup = Supervisor()
    assert sup.update(fresh(1.0)) is Decision.FLY
    assert sup.transitions == []


def test_stale_frame_hovers_at_once_and_recovers() -> None:
    sup = Supervisor(SupervisorConfig(stale_frame_s=0.3))
    assert sup.update(fresh(1.0)) is Decision.FLY
    # the newest frame is 0.31 s old: hover now
    assert sup.update(SupervisorInputs(1.31, 1.0, 1.30, 0.0)) is Decision.HOVER
    assert "stale camera frame" in sup.reason
    # 0.29 s old is still fine
    assert Supervisor().update(SupervisorInputs(1.29, 1.0, 1.28, 0.0)) is Decision.FLY
    # frames back: fly again
    assert sup.update(fresh(2.0)) is Decision.FLY
    kinds = [(t.previous, t.decision) for t in sup.transitions]
    assert kinds == [(Decision.FLY, Decision.HOVER), (Decision.HOVER, Decision.FLY)]


def test_slow_inference_hovers() -> None:
    sup = Supervisor()
    assert sup.update(SupervisorInputs(5.0, 4.99, 4.6, 0.0)) is Decision.HOVER
    assert "slow inference" in sup.reason
    assert Supervisor().update(SupervisorInputs(5.0, 4.99, None, 0.0)) is Decision.HOVER


def test_hover_that_lasts_lands_and_latches() -> None:
    sup = Supervisor(SupervisorConfig(hover_to_land_s=5.0))
    t0 = 10.0
    assert sup.update(SupervisorInputs(t0, t0 - 1.0, t0 - 1.0, 0.0)) is Decision.HOVER
    assert sup.update(SupervisorInputs(t0 + 4.9, t0 - 1.0, t0 - 1.0, 0.0)) is Decision.HOVER
    assert sup.update(SupervisorInputs(t0 + 5.0, t0 - 1.0, t0 - 1.0, 0.0)) is Decision.LAND
    assert "hover lasted" in sup.reason
    assert sup.update(fresh(t0 + 6.0)) is Decision.LAND  # latched


@pytest.mark.parametrize(
    ("kw", "text"),
    [
        ({"operator_stop": True}, "operator stop"),
        ({"vehicle_fault": "collision"}, "collision"),
        ({"battery_remaining": 0.1}, "battery"),
    ],
)
def test_landing_reasons(kw: dict[str, object], text: str) -> None:
    sup = Supervisor()
    assert sup.update(fresh(1.0, **kw)) is Decision.LAND
    assert text in sup.reason
    assert sup.transitions[-1].decision is Decision.LAND


def test_flight_time_limit() -> None:
    sup = Supervisor(SupervisorConfig(max_flight_time_s=60.0))
    assert sup.update(fresh(59.9)) is Decision.FLY
    assert sup.update(fresh(60.0)) is Decision.LAND


def test_geofence_rtl_latches_but_land_wins() -> None:
    sup = Supervisor(SupervisorConfig(max_distance_m=20.0))
    assert sup.update(fresh(1.0, distance_from_home_m=19.0)) is Decision.FLY
    assert sup.update(fresh(2.0, distance_from_home_m=20.5)) is Decision.RTL
    assert sup.update(fresh(3.0, distance_from_home_m=5.0)) is Decision.RTL
    assert sup.update(fresh(4.0, distance_from_home_m=5.0, operator_stop=True)) is Decision.LAND


def test_every_transition_has_a_reason() -> None:
    sup = Supervisor()
    sup.update(fresh(1.0))
    sup.update(SupervisorInputs(2.0, 1.0, 1.9, 0.0))
    sup.update(SupervisorInputs(2.1, 1.0, 2.05, 0.0))
    sup.update(fresh(3.0, operator_stop=True))
    assert all(t.reason for t in sup.transitions)
    assert sup.transitions[-1].decision is Decision.LAND


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="stale_frame_s"):
        SupervisorConfig(stale_frame_s=0.0)
    with pytest.raises(ConfigError, match="battery_floor"):
        SupervisorConfig(battery_floor=1.5)


def test_run_periodic_keeps_rate_survives_errors_and_stops() -> None:
    import threading
    import time

    from flight.periodic import run_periodic

    stop = threading.Event()
    ticks: list[float] = []
    errors: list[Exception] = []

    def tick() -> None:
        ticks.append(time.monotonic())
        if len(ticks) == 3:
            raise RuntimeError("one bad tick")
        if len(ticks) >= 10:
            stop.set()

    worker = threading.Thread(target=run_periodic, args=(tick, 0.01, stop, errors.append))
    worker.start()
    worker.join(timeout=5.0)
    assert not worker.is_alive()
    assert len(ticks) == 10 and len(errors) == 1
    # never faster than the rate (it waits between ticks; it does not burst)
    assert ticks[-1] - ticks[0] >= 9 * 0.01 * 0.9
