"""The pix2pix objective, as pure functions of tensors (no modules, no state).

``L = L_cGAN(G, D) + lambda * L_L1(G)`` with ``lambda = 100`` (Isola et al.; the paper's eq. 3-5):

* discriminator: ``0.5 * (BCE(D(x, y), 1) + BCE(D(x, G(x)), 0))`` -- the halved cross-entropy of
  pix2pix, ``ln 2 = 0.693`` when D cannot tell real from fake (the paper's "cGAN" column);
* generator: ``BCE(D(x, G(x)), 1)`` (the non-saturating form of ``log(1 - D)``) ``+ lambda *
  mean |y - G(x)|``, the L1 taken in the generator's normalised output space (-1, 1) as pix2pix does.

BCE is ``BCEWithLogitsLoss`` on raw logits, averaged over every patch logit and every sample.

Optional, not pix2pix (``near_weight > 0``): the L1 becomes a weighted mean ``sum w |y - G(x)| / sum w``
with ``w = 1 + near_weight`` on pixels whose true depth is nearer than ``near_depth`` and 1 elsewhere
(:func:`near_pixel_weights`). Why: the plain L1 treats every pixel alike, near pixels are few, and they
are the ones a controller crashes on (the shipped generator reads 0.3-1 m surfaces 15-40 % too far).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch.nn import functional

LAMBDA_L1 = 100.0
"""pix2pix's weight of the L1 term."""


class GeneratorLosses(NamedTuple):
    """The generator's loss and its two terms (``total = gan + lambda_l1 * l1``)."""

    total: torch.Tensor
    gan: torch.Tensor
    l1: torch.Tensor


class DiscriminatorLosses(NamedTuple):
    """The discriminator's loss ``total = 0.5 * (real + fake)`` and its two terms."""

    total: torch.Tensor
    real: torch.Tensor
    fake: torch.Tensor


def gan_loss(logits: torch.Tensor, target_is_real: bool) -> torch.Tensor:
    """Mean BCE-with-logits of every patch logit against an all-ones (real) or all-zeros target."""
    target = torch.ones_like(logits) if target_is_real else torch.zeros_like(logits)
    return functional.binary_cross_entropy_with_logits(logits, target)


def l1_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean absolute difference, over all elements or weighted by ``mask`` (bool: the elements where it
    is true; float: per-element weights, ``sum w |d| / sum w``)."""
    if pred.shape != target.shape:
        raise ValueError(f"l1_loss: pred {tuple(pred.shape)} and target {tuple(target.shape)} differ")
    diff = (pred - target).abs()
    if mask is None:
        return diff.mean()
    if mask.shape != diff.shape:
        raise ValueError(f"l1_loss: mask {tuple(mask.shape)} and pred {tuple(pred.shape)} differ")
    m = mask.to(diff.dtype)
    return (diff * m).sum() / m.sum().clamp_min(1e-12 if mask.is_floating_point() else 1.0)


def near_pixel_weights(target: torch.Tensor, near_threshold: float, near_weight: float) -> torch.Tensor:
    """Per-pixel L1 weights: ``1 + near_weight`` where ``target < near_threshold``, else 1.

    ``target`` and ``near_threshold`` are in the same space (the generator's normalised output: a
    threshold of ``normalize_depth(near_depth_m)``; the mapping is monotonic, so "nearer" is "smaller").
    """
    if near_weight < 0:
        raise ValueError(f"near_pixel_weights: near_weight must be >= 0, got {near_weight}")
    return 1.0 + near_weight * (target < near_threshold).to(target.dtype)


def discriminator_loss(real_logits: torch.Tensor, fake_logits: torch.Tensor) -> DiscriminatorLosses:
    """D's objective on a real pair and a generated pair (fake logits from a *detached* G output)."""
    real = gan_loss(real_logits, True)
    fake = gan_loss(fake_logits, False)
    return DiscriminatorLosses(0.5 * (real + fake), real, fake)


def generator_loss(
    fake_logits: torch.Tensor,
    fake: torch.Tensor,
    real: torch.Tensor,
    lambda_l1: float = LAMBDA_L1,
    l1_weights: torch.Tensor | None = None,
) -> GeneratorLosses:
    """G's objective: fool D on its pair, and stay close to the true depth in L1 (weighted by
    ``l1_weights`` if given, e.g. :func:`near_pixel_weights`)."""
    gan = gan_loss(fake_logits, True)
    l1 = l1_loss(fake, real, l1_weights)
    return GeneratorLosses(gan + lambda_l1 * l1, gan, l1)
