"""The attention figure: crossing geometry (pure) and a short real flight of a DARQN in Env-6."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from models.evaluation.attention import CrossingRule, crossing_score, person_in_body_frame, write_attention_figure


def test_body_frame_of_a_person_ahead_and_to_the_left() -> None:
    # drone at the origin facing north (ENU yaw pi/2): a person 2 m north, 1 m west is 2 ahead, 1 left
    fwd, left = person_in_body_frame((0.0, 0.0), math.pi / 2, (-1.0, 2.0))
    assert fwd == pytest.approx(2.0) and left == pytest.approx(1.0)
    fwd, left = person_in_body_frame((1.0, 1.0), 0.0, (0.0, 1.0))  # behind
    assert fwd == pytest.approx(-1.0) and left == pytest.approx(0.0)


def test_crossing_needs_ahead_near_the_path_and_walking_across() -> None:
    rule = CrossingRule(forward_m=(0.5, 4.0), lateral_m=0.8, crossing_deg=45.0)
    east = 0.0
    assert crossing_score((0.0, 0.0), east, (2.0, 0.3), math.pi / 2, rule) == pytest.approx(2.0)  # walking north
    assert crossing_score((0.0, 0.0), east, (2.0, 0.3), -math.pi / 2, rule) == pytest.approx(2.0)  # south, too
    assert crossing_score((0.0, 0.0), east, (2.0, 0.3), 0.0, rule) is None  # walking away along the path
    assert crossing_score((0.0, 0.0), east, (2.0, 0.3), math.pi, rule) is None  # walking towards the drone
    assert crossing_score((0.0, 0.0), east, (5.0, 0.0), math.pi / 2, rule) is None  # too far
    assert crossing_score((0.0, 0.0), east, (2.0, 1.5), math.pi / 2, rule) is None  # beside the path
    assert crossing_score((0.0, 0.0), east, (-2.0, 0.0), math.pi / 2, rule) is None  # behind


def test_figure_of_a_short_darqn_flight_in_env6(tmp_path: Path) -> None:
    from models.control.networks import default_config, make_network
    from models.control.trainer import export_policy

    ckpt = tmp_path / "darqn.pt"
    export_policy(make_network("darqn", default_config("darqn")), ckpt, half=True)
    data = write_attention_figure(tmp_path / "out", ckpt, world="Env-6", seed=0, max_episodes=8)
    att = np.asarray(data["attention"])
    assert att.shape == (10,) and att.sum() == pytest.approx(1.0, abs=1e-3) and (att >= 0).all()
    assert data["crossing"] or data["notes"]  # a crossing, or the fallback says why not
    assert Path(data["png"]).stat().st_size > 10_000
    assert json.loads((tmp_path / "out" / "attention_Env-6.json").read_text())["step"] == data["step"]


def test_a_world_without_people_is_refused(tmp_path: Path) -> None:
    from models.control.networks import default_config, make_network
    from models.control.trainer import export_policy

    ckpt = tmp_path / "darqn.pt"
    export_policy(make_network("darqn", default_config("darqn")), ckpt)
    with pytest.raises(ValueError, match="no people"):
        write_attention_figure(tmp_path, ckpt, world="Env-1")
