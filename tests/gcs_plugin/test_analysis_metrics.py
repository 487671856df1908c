"""Bag metrics against hand-computed values, on the same known flight in ROS 1 (MAVROS names), ROS 2 sqlite3
and ROS 2 MCAP, and on a bag written by our recorder."""

from __future__ import annotations

import math
from pathlib import Path

import analysis_bags as ab
import numpy as np
import pytest

from flight.actions import Action
from gcs_plugin.analysis.metrics import compute, energy_wh
from gcs_plugin.analysis.reader import read_bag
from gcs_plugin.analysis.report import summary
from gcs_plugin.analysis.series import FlightData, load_flight
from gcs_plugin.recorder import BagRecorder


def analyse(path: Path) -> tuple[FlightData, dict[str, object]]:
    data = read_bag([path], load_flight)
    return data, summary(data, compute(data))


@pytest.fixture(scope="module", params=["ros1-mavros", "ros2-sqlite3", "ros2-mcap-file"])
def known(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, FlightData, dict]:
    root = tmp_path_factory.mktemp(request.param)
    if request.param == "ros1-mavros":
        path = ab.mavros_bag(root / "flight.bag")
    elif request.param == "ros2-sqlite3":
        path = ab.ros2_bag(root / "flight", "sqlite3")
    else:
        path = ab.ros2_bag(root / "flight", "mcap") / "flight.mcap"  # a single MCAP file
    data, result = analyse(path)
    return request.param, data, result


def test_known_flight_metrics_match_hand_computed_values(known: tuple[str, FlightData, dict]) -> None:
    name, data, r = known
    assert r["skipped"] == []
    assert r["duration_s"] == pytest.approx(19.0, abs=1e-6)
    assert r["path_length_m"] == pytest.approx(ab.PATH_LENGTH_M, abs=1e-9)
    assert r["energy_wh"] == pytest.approx(ab.ENERGY_WH, rel=1e-9)
    assert r["energy_wh_per_m"] == pytest.approx(ab.ENERGY_WH / ab.PATH_LENGTH_M, rel=1e-9)
    assert r["wobble_count"] == ab.WOBBLES
    assert r["action_source"] == "command"
    straight = sum(ab.action(k) is Action.STRAIGHT for k in range(ab.DECISIONS))
    assert r["action_histogram"]["STRAIGHT"] == straight
    assert r["command_rate_hz"] == pytest.approx(5.0, rel=1e-6)
    assert r["camera_gaps"] == 1
    assert r["camera_max_gap_s"] == pytest.approx(1.0, abs=1e-6)  # frames at 5.0 s and 6.0 s, none between
    assert r["gaps"][0]["t_s"] == pytest.approx(5.0, abs=1e-6)
    assert r["camera_fps"] == pytest.approx((len(ab.camera_times()) - 1) / 19.0, rel=1e-6)
    assert r["min_clearance_m"] == pytest.approx(ab.MIN_DEPTH_M, abs=1e-6)
    assert r["min_clearance_t_s"] == pytest.approx(ab.MIN_DEPTH_T_S, abs=1e-6)
    assert r["altitude_min_m"] == pytest.approx(1.2, abs=1e-6) and r["altitude_max_m"] == pytest.approx(1.2, abs=1e-6)
    assert r["speed_max_m_s"] == pytest.approx(1.0, abs=1e-6)
    # other stacks' bags: no diagnostics, no frame -> command latency
    assert r["collisions"] is None and r["failsafes"] is None and r["latency_ms_p50"] is None
    hist = r["yaw_rate_histogram"]
    assert sum(hist["counts"]) == data.position_t.size - 1
    # the one 90 deg turn at t = 14 s, over one 0.1 s pose interval: 900 deg/s, clipped into the outer bin
    assert hist["counts"][-1] == 1
    expected_kinds = {
        "ros1-mavros": {"camera": "/camera/image_raw", "depth": "/camera/depth/image_rect",
                        "pose": "/mavros/local_position/pose", "velocity": "/mavros/local_position/velocity_local",
                        "altitude": "/mavros/altitude", "battery": "/mavros/battery",
                        "command": "/mavros/setpoint_velocity/cmd_vel"},
        "ros2-sqlite3": {"camera": "/camera/image/compressed", "depth": "/camera/depth/image_raw", "odometry": "/odom",
                         "battery": "/battery_state", "command": "/cmd_vel"},
    }
    assert r["topics"] == expected_kinds.get(name, expected_kinds["ros2-sqlite3"])


def test_json_summary_has_the_required_keys(known: tuple[str, FlightData, dict]) -> None:
    _, _, r = known
    for key in ("duration_s", "path_length_m", "wobble_count", "energy_wh_per_m", "topics", "skipped"):
        assert key in r
    assert r["replay"] is None


def _battery_data(t_s: list[float], volts: list[float], amps: list[float]) -> FlightData:
    data = FlightData("x", 2, 0, 10, {"battery": "/b"}, {"/b": "sensor_msgs/msg/BatteryState"}, {"/b": len(t_s)})
    data.battery_t = (np.asarray(t_s) * 1e9).astype(np.int64)
    data.voltage, data.current = np.asarray(volts, float), np.asarray(amps, float)
    return data


def test_energy_counts_discharge_only_with_the_ros_sign() -> None:
    # 2 samples 3600 s apart at 10 V, -2 A: 20 W for one hour = 20 Wh
    assert energy_wh(_battery_data([0, 3600], [10, 10], [-2, -2])) == pytest.approx(20.0)
    # positive current is charging (ROS convention): nothing discharged
    assert energy_wh(_battery_data([0, 3600], [10, 10], [2, 2])) == pytest.approx(0.0)
    # NaN (not measured) samples are left out; fewer than two valid samples: unknown
    assert energy_wh(_battery_data([0, 1800, 3600], [10, math.nan, 10], [-1, -1, -1])) == pytest.approx(10.0)
    assert energy_wh(_battery_data([0, 3600], [10, 10], [math.nan, -1])) is None


def test_our_recorded_flight(tmp_path: Path) -> None:
    class Alternate:
        def __init__(self) -> None:
            self.k = 0

        def reset(self) -> None:
            self.k = 0

        def act(self, observation: object) -> Action:
            self.k += 1
            return (Action.STRAIGHT, Action.LEFT, Action.RIGHT)[self.k % 3]

    actions = ab.our_flight(tmp_path / "ours", lambda rgb: np.full(rgb.shape[:2], 4.0, np.float32), Alternate())
    data, r = analyse(tmp_path / "ours")
    assert r["skipped"] == []
    assert set(r["topics"]) == {"camera", "depth", "command", "odometry", "battery", "action", "q_values",
                                "attention", "events"}
    assert r["action_source"] == "topic"
    assert r["action_histogram"] == {a.name: actions.count(int(a)) for a in Action}
    assert r["latency_ms_p50"] == pytest.approx(15.0, abs=1e-6)  # log time - header stamp of cmd_vel
    assert r["latency_ms_max"] == pytest.approx(15.0, abs=1e-6)
    assert r["collisions"] == 1
    assert [f["message"] for f in r["failsafes"]] == ["stale frame: hover"]
    assert r["failsafes"][0]["age_s"] == "0.4"
    assert r["path_length_m"] == pytest.approx(179 / 30, rel=1e-9)
    assert r["speed_mean_m_s"] == pytest.approx(1.0, abs=1e-6)
    assert r["min_clearance_m"] == pytest.approx(4.0)
    assert r["camera_frames"] == 180 and r["camera_gaps"] == 0
    assert data.q_values.shape == (len(actions), 3) and data.attention.shape == (len(actions), 10)
    # 16 V at 12 A discharge over 150 frames (5 s) between the first and last battery sample
    volts = [16.0 - i * 0.001 for i in range(0, 180, 30)]
    t = [i / 30 for i in range(0, 180, 30)]
    expected = sum((volts[k] + volts[k + 1]) / 2 * 12.0 * (t[k + 1] - t[k]) for k in range(len(t) - 1)) / 3600
    assert r["energy_wh"] == pytest.approx(expected, rel=1e-6)


def test_the_rangefinder_against_a_drifting_estimate(tmp_path: Path) -> None:
    """Odometry whose height rises 0.2 m/s while the rangefinder reads the true 1.2 m: the readings in range
    count, one at the sensor's maximum does not, one under its minimum reads as the minimum, and the height
    disagreement is the drift at each reading (the estimate interpolated between odometry samples)."""
    bag, t0 = tmp_path / "drift", 1_750_000_000_000_000_000
    with BagRecorder(bag) as rec:
        for k in range(51):  # 5 s of odometry at 10 Hz
            t = t0 + k * 100_000_000
            rec.record_odometry((0.0, 0.0, 1.2 + 0.02 * k), (0.0, 0.0, 0.0), 0.0, stamp_ns=t, log_time_ns=t)
        for k in range(1, 50, 2):  # readings half-way between odometry samples
            t = t0 + k * 50_000_000
            rec.record_rangefinder(1.2, 0.1, 10.0, t, log_time_ns=t)
        rec.record_rangefinder(10.0, 0.1, 10.0, t0 + 4_975_000_000, log_time_ns=t0 + 4_975_000_000)  # no return
        rec.record_rangefinder(0.0, 0.1, 10.0, t0 + 4_980_000_000, log_time_ns=t0 + 4_980_000_000)  # on the floor
    _, r = analyse(bag)
    assert r["topics"]["rangefinder"] == "/uav_oa/rangefinder"
    assert r["rangefinder_readings"] == 26
    assert r["rangefinder_min_m"] == pytest.approx(0.1) and r["rangefinder_median_m"] == pytest.approx(1.2)
    drift = np.abs(1.2 + 0.1 * np.arange(1, 50, 2) * 0.1 - 1.2)  # 0.2 m/s at t = 0.05, 0.15, ... 4.85 s
    drift = np.append(drift, 1.2 + 0.2 * 4.98 - 0.1)
    assert r["height_disagreement_max_m"] == pytest.approx(drift.max(), abs=1e-6)
    assert r["height_disagreement_p95_m"] == pytest.approx(np.percentile(drift, 95), abs=1e-6)
