"""Replay: a controller replayed on its own flight agrees 100 %; another controller's agreement equals what
running it directly on the same frames gives; decisions, frames and loaders behave as documented."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import analysis_bags as ab
import cv2
import numpy as np
import pytest

from flight.actions import Action
from flight.observation import History, depth_to_observation
from flight.policy import StraightPolicy
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.reader import FlightBag, read_bag
from gcs_plugin.analysis.replay import (
    ReplayResult,
    decision_points,
    frame_indices,
    load_controller,
    load_depth_fn,
    recorded_depth,
    replay,
)
from gcs_plugin.analysis.series import load_flight


def brightness_depth(rgb: np.ndarray) -> np.ndarray:
    """Brighter is nearer: 0.5 m (white) .. 9.5 m (black)."""
    gray = rgb.astype(np.float32).mean(axis=2) / 255.0
    return (0.5 + 9.0 * (1.0 - gray)).astype(np.float32)


class AwayFromNear:
    """Turn away from the nearer half of the mean of the history's valid observations (uses the window)."""

    def __init__(self, margin: float = 0.02) -> None:
        self.margin = margin

    def reset(self) -> None:
        return None

    def act(self, observation: History) -> Action:
        mean = observation.frames[observation.mask].mean(axis=0)
        left, right = float(mean[:, :42].mean()), float(mean[:, 42:].mean())
        if abs(left - right) < self.margin:
            return Action.STRAIGHT
        return Action.RIGHT if left < right else Action.LEFT


class NewestOnly:
    """Like :class:`AwayFromNear` but on the newest observation and with another margin."""

    def reset(self) -> None:
        return None

    def act(self, observation: History) -> Action:
        newest = observation.frames[-1]
        left, right = float(newest[:, :42].mean()), float(newest[:, 42:].mean())
        if abs(left - right) < 0.05:
            return Action.STRAIGHT
        return Action.RIGHT if left < right else Action.LEFT


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    path = tmp_path_factory.mktemp("replay") / "flight"
    actions = ab.our_flight(path, brightness_depth, AwayFromNear())
    assert len(set(actions)) == 3, "the scene should make the controller use every action"
    return path, actions


def run(path: Path, controller: object, depth: object = brightness_depth, frame_depth: bool = False) -> ReplayResult:
    def use(bag: FlightBag) -> ReplayResult:
        data = load_flight(bag)
        dep = recorded_depth(bag, data) if depth == "recorded" else depth
        return replay(bag, data, dep, controller, frame_depth=frame_depth or depth == "recorded",  # type: ignore
                      progress=False)

    return read_bag([path], use)


def test_a_controller_agrees_with_itself(flown: tuple[Path, list[int]]) -> None:
    path, actions = flown
    result = run(path, AwayFromNear())
    assert result.decisions == len(actions) == 30
    assert result.replayed == actions
    assert result.agreement == 1.0 and result.differences() == []
    assert np.trace(np.asarray(result.confusion)) == len(actions)
    # the bag's recorded (predicted) depth as the depth source gives the same decisions
    assert run(path, AwayFromNear(), "recorded").agreement == 1.0


def test_another_controller_agrees_as_much_as_running_it_directly(flown: tuple[Path, list[int]]) -> None:
    path, recorded = flown
    history = History()
    direct = []
    for i in range(0, 180, 6):  # the decision frames, decoded from the JPEG the bag holds
        _, buf = cv2.imencode(".jpg", ab.scene_frame(i)[:, :, ::-1])
        history.push(depth_to_observation(brightness_depth(ab.decode_jpeg(buf.tobytes()))))
        direct.append(int(NewestOnly().act(history)))
    expected = sum(a == b for a, b in zip(direct, recorded, strict=True)) / len(recorded)
    result = run(path, NewestOnly())
    assert result.replayed == direct
    assert result.agreement == pytest.approx(expected)
    assert expected < 1.0  # really a different controller
    diffs = result.differences()
    assert len(diffs) == sum(a != b for a, b in zip(direct, recorded, strict=True))
    assert all(0.0 <= t <= 6.0 for t, _, _ in diffs)
    out = result.to_dict()
    assert out["agreement_pct"] == pytest.approx(100 * expected)
    assert out["differences_total"] == len(diffs)


def test_a_baseline_policy_replays(flown: tuple[Path, list[int]]) -> None:
    path, recorded = flown
    result = run(path, StraightPolicy())
    assert result.agreement == pytest.approx(recorded.count(int(Action.STRAIGHT)) / len(recorded))


def test_decisions_and_frames_of_other_bags(tmp_path: Path) -> None:
    bag = ab.mavros_bag(tmp_path / "f.bag")
    data = read_bag([bag], load_flight)
    decisions = decision_points(data)
    assert len(decisions) == ab.DECISIONS
    assert [d.recorded for d in decisions] == [ab.action(k) for k in range(ab.DECISIONS)]
    idx = frame_indices(data, decisions)
    # MAVROS setpoints carry their own send time as stamp: the newest frame at that stamp
    assert idx[0] == 0 and idx[5] == 30  # t = 1.0 s -> frame 30
    assert idx[27] == 150  # t = 5.4 s: in the camera gap, the newest frame is the one at 5.0 s
    # a bag without decisions: one every 0.2 s of camera time, nothing to compare with
    m = ab.Msgs(ab.ros2_store(), False)
    cam = [(ab.ns(i / 30), m.compressed(ab.ns(i / 30), ab.rgb_frame(i))) for i in range(61)]
    only = ab.write_ros2(tmp_path / "cam", [("/cam/compressed", "sensor_msgs/msg/CompressedImage", cam)], "mcap")
    result = run(only, StraightPolicy())
    assert result.decisions == 11 and result.compared == 0 and result.agreement is None


def test_loaders_fail_clearly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(AnalysisError, match="needs --checkpoint"):
        load_controller("darqn")
    with pytest.raises(AnalysisError, match="no such file"):
        load_controller("dqn", tmp_path / "missing.pt")
    with pytest.raises(AnalysisError, match="unknown policy"):
        load_controller("ppo")
    with pytest.raises(AnalysisError, match="takes no --checkpoint"):
        load_controller("straight", tmp_path)
    assert load_controller("random", seed=3).act(History()) in tuple(Action)
    # the depth network is looked up lazily; a stand-in module shows the adapter
    fake = types.ModuleType("models.depth.estimator")

    class DepthEstimator:
        @classmethod
        def load(cls, checkpoint: object = None) -> DepthEstimator:
            inst = cls()
            inst.checkpoint = checkpoint  # type: ignore[attr-defined]
            return inst

        def predict(self, rgb: np.ndarray) -> np.ndarray:
            return np.full(rgb.shape[:2], 2.5)

    fake.DepthEstimator = DepthEstimator  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "models.depth.estimator", fake)
    depth = load_depth_fn(tmp_path / "w.pt")
    out = depth(np.zeros((4, 6, 3), np.uint8))
    assert out.dtype == np.float32 and out.shape == (4, 6) and float(out[0, 0]) == 2.5
    monkeypatch.setitem(sys.modules, "models.depth.estimator", None)  # import fails
    with pytest.raises(AnalysisError, match="depth network is not available"):
        load_depth_fn()


def test_replay_needs_a_camera(tmp_path: Path) -> None:
    m = ab.Msgs(ab.ros2_store(), False)
    odom = [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(5)]
    bag = ab.write_ros2(tmp_path / "b", [("/odom", "nav_msgs/msg/Odometry", odom)], "mcap")
    with pytest.raises(AnalysisError, match="needs a camera topic"):
        run(bag, StraightPolicy())
