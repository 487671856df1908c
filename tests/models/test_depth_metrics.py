"""Depth metrics against known arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from models.depth.metrics import MetricAccumulator, depth_metrics, valid_mask


def test_metrics_on_valid_pixels_only() -> None:
    true = np.array([1.0, 2.0, 4.0, np.inf, 0.2, 12.0, np.nan])
    pred = np.array([1.1, 2.0, 2.5, 5.0, 5.0, 5.0, 5.0])
    m = depth_metrics(pred, true)
    assert m.n_valid == 3
    assert m.l1_m == pytest.approx((0.1 + 0.0 + 1.5) / 3)
    assert m.abs_rel == pytest.approx((0.1 / 1.0 + 0.0 + 1.5 / 4.0) / 3)
    assert m.rmse_m == pytest.approx(math.sqrt((0.01 + 0.0 + 2.25) / 3))
    # ratios 1.1, 1.0, 1.6: delta1 (1.25) 2/3, delta2 (1.5625) 2/3, delta3 (1.953) 1
    assert (m.delta1, m.delta2, m.delta3) == pytest.approx((2 / 3, 2 / 3, 1.0))


def test_predictions_are_clipped_to_the_valid_range() -> None:
    m = depth_metrics(np.array([0.01, 50.0, np.inf]), np.array([0.3, 10.0, 10.0]))
    assert m.l1_m == pytest.approx(0.0) and m.delta1 == 1.0


def test_accumulator_pools_pixels() -> None:
    rng = np.random.default_rng(0)
    true = rng.uniform(0.3, 10.0, (4, 8, 8))
    pred = true * rng.uniform(0.7, 1.4, true.shape)
    acc = MetricAccumulator()
    acc.add(pred[:1], true[:1])
    acc.add(pred[1:], true[1:])
    whole = depth_metrics(pred, true)
    pooled = acc.result().as_dict()
    for key, b in whole.as_dict().items():
        if key == "delta1_by_depth":
            for band, v in b.items():
                assert pooled[key][band] == pytest.approx(v)
        else:
            assert pooled[key] == pytest.approx(b)


def test_delta1_by_true_depth_band() -> None:
    # true 0.5 (ratio 1.4: miss), 0.8 (1.1: hit) in 0.3-1; 1.5 (1.0: hit) in 1-2; 10.0 (1.0) in 7-10
    true = np.array([0.5, 0.8, 1.5, 10.0, np.inf])
    pred = np.array([0.7, 0.88, 1.5, 10.0, 3.0])
    bands = depth_metrics(pred, true).delta1_by_depth
    assert list(bands) == ["0.3-1", "1-2", "2-4", "4-7", "7-10"]
    assert bands["0.3-1"] == pytest.approx({"share": 0.5, "delta1": 0.5})
    assert bands["1-2"] == pytest.approx({"share": 0.25, "delta1": 1.0})
    assert bands["7-10"] == pytest.approx({"share": 0.25, "delta1": 1.0})  # 10 m itself is in the last band
    assert bands["2-4"]["share"] == 0.0 and math.isnan(bands["2-4"]["delta1"])
    assert sum(b["share"] for b in bands.values()) == pytest.approx(1.0)


def test_no_valid_pixel_gives_nan() -> None:
    m = depth_metrics(np.ones(3), np.array([np.inf, 0.1, 11.0]))
    assert m.n_valid == 0 and math.isnan(m.delta1)
    assert not valid_mask(np.array([np.inf])).any()


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="shape"):
        depth_metrics(np.ones(3), np.ones(4))


def test_delta1_by_surface_and_the_wall_filled_views() -> None:
    """Two views: one all wall (the first row read 2x too far), one floor + ceiling; counts by hand."""
    from sim.surfaces import CEILING, FLOOR, SURFACES, WALL

    true = np.full((2, 2, 4), 2.0)
    pred = true.copy()
    pred[0, 0, :] = 4.0  # 4 of the wall view's 8 pixels wrong
    pred[1, 1, 3] = 3.0  # 1 of the floor pixels wrong
    labels = np.zeros((2, 2, 4), dtype=np.uint8)
    labels[0] = WALL
    labels[1, 0], labels[1, 1] = CEILING, FLOOR
    true[1, 0, 0] = np.inf  # an invalid ceiling pixel: counted nowhere
    m = depth_metrics(pred, true, surface=labels)
    assert m.n_valid == 15 and m.delta1 == pytest.approx(10 / 15)
    s = m.delta1_by_surface
    assert list(s) == list(SURFACES[1:])
    assert s["wall"] == {"share": pytest.approx(8 / 15), "delta1": 0.5}
    assert s["floor"]["delta1"] == pytest.approx(3 / 4)
    assert s["ceiling"] == {"share": pytest.approx(3 / 15), "delta1": 1.0}
    assert math.isnan(s["person"]["delta1"]) and s["person"]["share"] == 0.0
    assert m.wall_filled == {"views": 1.0, "share": pytest.approx(8 / 15), "delta1": 0.5,
                             "delta1_rest": pytest.approx(6 / 7)}
    unlabelled = depth_metrics(pred, true)
    assert unlabelled.delta1_by_surface == {} and unlabelled.wall_filled is None


def test_surface_labels_must_match_and_be_given_throughout() -> None:
    acc = MetricAccumulator()
    t = np.full((4, 4), 2.0)
    with pytest.raises(ValueError, match="surface labels"):
        acc.add(t, t, np.zeros((4, 3), dtype=np.uint8))
    acc.add(t, t, np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="some images and not for others"):
        acc.add(t, t)


def test_metrics_name_the_surfaces_as_the_simulator_does() -> None:
    from models.depth import metrics
    from sim.surfaces import SURFACES, WALL

    assert metrics._SURFACE_NAMES == SURFACES and metrics._WALL == WALL
