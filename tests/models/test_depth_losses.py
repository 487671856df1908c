"""The pix2pix objective against hand computations on tiny tensors."""

from __future__ import annotations

import math

import pytest
import torch

from models.depth.losses import (
    LAMBDA_L1,
    discriminator_loss,
    gan_loss,
    generator_loss,
    l1_loss,
    near_pixel_weights,
)


def _softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_gan_loss_is_bce_with_logits() -> None:
    logits = torch.tensor([[0.0, 2.0], [-1.0, math.log(3.0)]])
    # BCE(x, 1) = log(1 + e^-x); BCE(x, 0) = log(1 + e^x)
    real = (_softplus(-0.0) + _softplus(-2.0) + _softplus(1.0) + _softplus(-math.log(3.0))) / 4
    fake = (_softplus(0.0) + _softplus(2.0) + _softplus(-1.0) + _softplus(math.log(3.0))) / 4
    assert float(gan_loss(logits, True)) == pytest.approx(real, rel=1e-6)
    assert float(gan_loss(logits, False)) == pytest.approx(fake, rel=1e-6)
    assert float(gan_loss(torch.zeros(3), True)) == pytest.approx(math.log(2.0), rel=1e-6)


def test_discriminator_loss_halves_the_sum() -> None:
    real_logits = torch.tensor([0.0, 2.0])
    fake_logits = torch.tensor([-1.0])
    real = (math.log(2.0) + _softplus(-2.0)) / 2
    fake = _softplus(-1.0)
    d = discriminator_loss(real_logits, fake_logits)
    assert float(d.real) == pytest.approx(real, rel=1e-6)
    assert float(d.fake) == pytest.approx(fake, rel=1e-6)
    assert float(d.total) == pytest.approx(0.5 * (real + fake), rel=1e-6)
    # at equilibrium (D outputs 0.5 everywhere) the cGAN loss is ln 2
    assert float(discriminator_loss(torch.zeros(4), torch.zeros(4)).total) == pytest.approx(math.log(2.0))


def test_l1_and_generator_loss() -> None:
    pred = torch.tensor([1.0, 2.0, 3.0])
    target = torch.tensor([1.0, 0.0, 5.0])
    assert float(l1_loss(pred, target)) == pytest.approx(4.0 / 3.0)
    assert float(l1_loss(pred, target, torch.tensor([True, True, False]))) == pytest.approx(1.0)
    fake_logits = torch.tensor([math.log(3.0)])  # D(fake) = 0.75 -> BCE to "real" = -log 0.75
    g = generator_loss(fake_logits, pred, target)
    assert LAMBDA_L1 == 100.0
    assert float(g.gan) == pytest.approx(-math.log(0.75), rel=1e-6)
    assert float(g.l1) == pytest.approx(4.0 / 3.0)
    assert float(g.total) == pytest.approx(-math.log(0.75) + 100.0 * 4.0 / 3.0, rel=1e-6)
    assert float(generator_loss(fake_logits, pred, target, lambda_l1=0.0).total) == pytest.approx(-math.log(0.75))


def test_l1_shape_mismatch_is_an_error() -> None:
    with pytest.raises(ValueError, match="differ"):
        l1_loss(torch.zeros(2), torch.zeros(3))


def test_near_weighted_l1_against_a_hand_computation() -> None:
    pred = torch.tensor([1.0, 2.0, 3.0])
    target = torch.tensor([-0.5, 0.0, 5.0])  # errors 1.5, 2, 2
    w = near_pixel_weights(target, near_threshold=-0.2, near_weight=3.0)
    assert w.tolist() == [4.0, 1.0, 1.0]  # only the first pixel is nearer than the threshold
    assert float(l1_loss(pred, target, w)) == pytest.approx((4 * 1.5 + 2 + 2) / 6.0)
    assert float(generator_loss(torch.tensor([0.0]), pred, target, 1.0, w).l1) == pytest.approx(10.0 / 6.0)
    assert near_pixel_weights(target, -0.2, 0.0).tolist() == [1.0, 1.0, 1.0]  # weight 0: the plain L1
    with pytest.raises(ValueError, match="near_weight"):
        near_pixel_weights(target, 0.0, -1.0)
    with pytest.raises(ValueError, match="mask"):
        l1_loss(pred, target, torch.ones(2))
