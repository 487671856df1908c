"""The flown distance of ``uav-oa fly``: its path samples carry each position's reception time, so a stalled
ground-station loop (positions late, then at once) does not turn flight into a jump that is left out."""

from __future__ import annotations

import pytest

from flight.metrics import flown_distance
from gcs_plugin.fly import POSITION_JUMP_M_S, path_sample
from gcs_plugin.link import TelemetrySnapshot


def _stalled_reads() -> tuple[list[float], list[TelemetrySnapshot]]:
    """Reads every 0.1 s of a vehicle flying 1 m/s north; no position arrives from 1.0 s to 2.5 s, then the
    newest does. The read times and what each read saw."""
    reads, seen = [], []
    for i in range(40):
        t = 0.1 * i
        received = t if not 1.0 < t < 2.5 else 1.0  # stale: the position received at 1.0 s
        reads.append(t)
        seen.append(TelemetrySnapshot(position_ned=(received, 0.0, -2.0), position_time=received))
    return reads, seen


def test_a_stall_of_the_telemetry_is_flown_distance_not_a_jump() -> None:
    reads, seen = _stalled_reads()
    samples = [path_sample(s) for s in seen]
    flown = flown_distance([t for t, _ in samples], [p for _, p in samples], POSITION_JUMP_M_S)
    assert flown == pytest.approx(3.9)  # 0 -> 3.9 m, all of it
    stamped_when_read = flown_distance(reads, [p for _, p in samples], POSITION_JUMP_M_S)
    assert stamped_when_read == pytest.approx(3.9 - 1.5)  # what reading times made of it: 1.5 m left out


def test_a_respawn_is_still_a_jump() -> None:
    seen = [TelemetrySnapshot(position_ned=(x, 0.0, -2.0), position_time=t)
            for t, x in ((0.0, 0.0), (0.1, 0.1), (0.2, 5.0), (0.3, 5.1))]
    samples = [path_sample(s) for s in seen]
    assert flown_distance([t for t, _ in samples], [p for _, p in samples], POSITION_JUMP_M_S) == pytest.approx(0.2)


def test_before_any_position_the_read_time_stands_in() -> None:
    t, position = path_sample(TelemetrySnapshot())
    assert t > 0 and all(p != p for p in position)  # NaN: left out by flown_distance
