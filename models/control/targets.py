"""TD targets, the dueling aggregation and the TD loss (pure tensor functions, no state).

Which target each algorithm uses (``target_kind``):

* ``dqn``: the paper's loss, ``y = r + gamma (1 - terminated) max_a' Q(s', a'; w^-)``.
* ``d3qn``, ``drqn``, ``darqn``: double Q-learning (van Hasselt et al.), the action chosen by the
  online network and valued by the target network,
  ``y = r + gamma (1 - terminated) Q(s', argmax_a' Q(s', a'; w); w^-)``. D3QN is double-Q by
  definition; the paper does not say which target its DRQN/DARQN use, and we give the recurrent
  networks the same double-Q target so that they differ from D3QN only in their memory.

Only ``terminated`` (a collision, or the goal) cuts the bootstrap; a time-limit truncation bootstraps
from the stored next observation. ``gamma`` is 0.99 in the paper.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as nnf

GAMMA = 0.99
"""Discount factor of the paper."""

TARGET_KINDS = {"dqn": "max", "d3qn": "double", "drqn": "double", "darqn": "double"}
"""Algorithm name -> ``"max"`` (plain DQN target) or ``"double"`` (double-Q target)."""


def dueling_aggregate(value: Tensor, advantage: Tensor) -> Tensor:
    """Q = V + A - mean_a A (Wang et al., eq. 9): ``value`` (B, 1), ``advantage`` (B, A) -> (B, A)."""
    if value.dim() != 2 or value.shape[1] != 1 or advantage.dim() != 2 or advantage.shape[0] != value.shape[0]:
        raise ValueError(
            f"dueling_aggregate needs value (B, 1) and advantage (B, A), got {tuple(value.shape)}, "
            f"{tuple(advantage.shape)}"
        )
    return value + advantage - advantage.mean(dim=1, keepdim=True)


def _check(rewards: Tensor, terminated: Tensor, *qs: Tensor) -> None:
    if rewards.shape != terminated.shape:
        raise ValueError(f"rewards {tuple(rewards.shape)} and terminated {tuple(terminated.shape)} differ in shape")
    for q in qs:
        if q.shape[:-1] != rewards.shape:
            raise ValueError(f"Q-values {tuple(q.shape)} must be rewards' shape {tuple(rewards.shape)} + (A,)")


def dqn_target(rewards: Tensor, terminated: Tensor, next_q_target: Tensor, gamma: float = GAMMA) -> Tensor:
    """``r + gamma (1 - terminated) max_a' Q_target(s', a')``; ``next_q_target`` is ``rewards.shape + (A,)``."""
    _check(rewards, terminated, next_q_target)
    not_done = 1.0 - terminated.to(rewards.dtype)
    return rewards + gamma * not_done * next_q_target.max(dim=-1).values


def double_q_target(
    rewards: Tensor, terminated: Tensor, next_q_online: Tensor, next_q_target: Tensor, gamma: float = GAMMA
) -> Tensor:
    """``r + gamma (1 - terminated) Q_target(s', argmax_a' Q_online(s', a'))``."""
    _check(rewards, terminated, next_q_online, next_q_target)
    best = next_q_online.argmax(dim=-1, keepdim=True)
    not_done = 1.0 - terminated.to(rewards.dtype)
    return rewards + gamma * not_done * next_q_target.gather(-1, best).squeeze(-1)


def td_target(
    kind: str,
    rewards: Tensor,
    terminated: Tensor,
    next_q_online: Tensor,
    next_q_target: Tensor,
    gamma: float = GAMMA,
) -> Tensor:
    """The target of ``kind`` (``"max"`` or ``"double"``, see :data:`TARGET_KINDS`), without gradient."""
    with torch.no_grad():
        if kind == "max":
            return dqn_target(rewards, terminated, next_q_target, gamma)
        if kind == "double":
            return double_q_target(rewards, terminated, next_q_online, next_q_target, gamma)
    raise ValueError(f"unknown target kind {kind!r}; choose 'max' or 'double'")


def td_loss(q_taken: Tensor, target: Tensor, loss: str = "huber", mask: Tensor | None = None) -> Tensor:
    """Mean TD loss over the entries where ``mask`` is True (all when None).

    ``loss="mse"`` is the paper's squared Bellman residual; ``"huber"`` (smooth L1, delta 1) equals half
    of it for |delta| <= 1 and grows linearly beyond, the error clipping of DQN (Mnih et al. 2015).
    """
    if q_taken.shape != target.shape:
        raise ValueError(f"q_taken {tuple(q_taken.shape)} and target {tuple(target.shape)} differ in shape")
    if loss == "huber":
        per = nnf.smooth_l1_loss(q_taken, target, reduction="none")
    elif loss == "mse":
        per = nnf.mse_loss(q_taken, target, reduction="none")
    else:
        raise ValueError(f"unknown loss {loss!r}; choose 'huber' or 'mse'")
    if mask is None:
        return per.mean()
    if mask.shape != per.shape:
        raise ValueError(f"mask {tuple(mask.shape)} must match the loss shape {tuple(per.shape)}")
    m = mask.to(per.dtype)
    return (per * m).sum() / m.sum().clamp_min(1.0)
