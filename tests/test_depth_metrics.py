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
    for a, b in zip(acc.result().as_dict().values(), whole.as_dict().values(), strict=True):
        assert a == pytest.approx(b)


def test_no_valid_pixel_gives_nan() -> None:
    m = depth_metrics(np.ones(3), np.array([np.inf, 0.1, 11.0]))
    assert m.n_valid == 0 and math.isnan(m.delta1)
    assert not valid_mask(np.array([np.inf])).any()


def test_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="shape"):
        depth_metrics(np.ones(3), np.ones(4))
