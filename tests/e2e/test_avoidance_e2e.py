"""End to end: the shipped controller avoids in a test world where going straight collides.

Two real processes (``uav-oa sitl`` in Env-5, the enclosed area with poles, and ``uav-oa fly``), real
MAVSDK over UDP loopback, the SITL's true-depth stream, the flight's bag read back with rosbags. The same
start pose (``--seed``) is flown twice: by the plugin's default controller, the shipped DARQN, which must
fly the whole time without a collision and really move (not circle on the spot), and by ``--policy
straight``, which must collide (so the world is not trivially empty). In Env-5 the shipped DARQN lasted
947 +- 180 steps over 200 evaluation episodes, 179 of them the full 1000 (``results/control_eval.md``);
straight collides after ~10 s.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

from cli_harness import FLY_UP_S, fly, read_bag, sitl, summary_of, true_depth_video
from conftest import free_udp_ports

from gcs_plugin import topics

WORLD = "Env-5"
SEED = "5"
DURATION_S = 30.0
"""Seconds of avoidance: 150 decisions, three times what straight flight lasts in Env-5 (46 steps)."""
STRAIGHT_SPEED_MPS = 1.0


def _flight(tmp_path: Path, name: str, policy: str) -> tuple[dict[str, object], Path]:
    bag = tmp_path / name
    api, video = free_udp_ports(2)
    with sitl(api, *true_depth_video(video), "--seed", SEED, first_frame=f"depth+udp://127.0.0.1:{video}",
              world=WORLD):
        pilot = fly(api, "--depth-source", "true", "--depth-url", f"depth+udp://127.0.0.1:{video}",
                    "--policy", policy, "--duration", f"{DURATION_S:g}", bag=bag)
        try:
            pilot.finish(FLY_UP_S + DURATION_S + 90.0)
        finally:
            pilot.kill()
        summary = summary_of(pilot)
        assert summary["landed"] is True, pilot.describe()
    return summary, bag


def _odometry_path(bag: Path) -> tuple[float, float]:
    """(horizontal path length, farthest distance from the first pose) from the bag's odometry."""
    odo = [(m.pose.pose.position.x, m.pose.pose.position.y) for _, m in read_bag(bag)[topics.ODOMETRY.name]]
    path = sum(math.dist(a, b) for a, b in itertools.pairwise(odo))
    reach = max(math.dist(odo[0], p) for p in odo)
    return path, reach


def test_shipped_controller_avoids_where_straight_collides(tmp_path: Path) -> None:
    summary, bag = _flight(tmp_path, "darqn", "darqn")
    assert summary["collisions"] == 0, summary
    assert summary["end_reason"] == "duration", summary
    assert summary["steps"] >= 0.9 * DURATION_S / 0.2, summary
    # it really moved: at least half of straight speed x time, and the bag's odometry agrees within 10 %
    assert summary["distance_m"] >= 0.5 * STRAIGHT_SPEED_MPS * DURATION_S, summary
    path, reach = _odometry_path(bag)
    assert abs(path - summary["distance_m"]) <= 0.1 * summary["distance_m"], (path, summary)
    assert reach >= 3.0, f"reach {reach:.1f} m: circling on the spot is not avoiding"
    # the bag has every topic a true-depth flight writes
    msgs = read_bag(bag)
    for topic in (topics.CMD_VEL, topics.ODOMETRY, topics.ACTION, topics.DEPTH, topics.BATTERY, topics.EVENTS,
                  topics.Q_VALUES):
        assert msgs.get(topic.name), f"no {topic.name} in the bag: {sorted(msgs)}"

    straight, _ = _flight(tmp_path, "straight", "straight")
    assert straight["collisions"] >= 1, straight
