"""Temporal attention of Singla et al. (pure: no state, no I/O).

For the feature vectors ``v_i`` of the last L observations (oldest first) and the LSTM hidden state
``h_{t-1}``::

    e_i = w^T tanh(W_a h_{t-1} + U_a v_i + b_a)        (B, L)
    a_i = softmax_i(e_i)  over the valid (non-padding) steps only
    phi = sum_i a_i v_i                                 (B, m)

Sizes as in the paper: ``v_i`` in R^m (encoder output), ``h`` in R^r (LSTM hidden), ``a`` the attention
size; ``w, b_a`` in R^a, ``W_a`` in R^(a x r), ``U_a`` in R^(a x m).

Masked steps get exactly zero weight. A row whose mask is all False (which the networks never produce:
the newest observation is always valid) gets uniform weights instead of NaN.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


def masked_softmax(scores: Tensor, mask: Tensor) -> Tensor:
    """Softmax over the last dim of ``scores`` (B, L), with weight exactly 0 where ``mask`` (B, L) is False."""
    if scores.shape != mask.shape:
        raise ValueError(f"scores {tuple(scores.shape)} and mask {tuple(mask.shape)} must have the same shape")
    filled = scores.masked_fill(~mask.bool(), torch.finfo(scores.dtype).min)
    return torch.softmax(filled, dim=-1)


def temporal_attention(
    h: Tensor, v: Tensor, mask: Tensor, W_a: Tensor, U_a: Tensor, b_a: Tensor, w: Tensor
) -> tuple[Tensor, Tensor]:
    """The paper's equation as a function: returns ``(phi (B, m), weights (B, L))``.

    Args:
        h: (B, r) hidden state ``h_{t-1}``.
        v: (B, L, m) feature vectors, oldest first.
        mask: (B, L) True where ``v`` holds a real observation.
        W_a: (a, r); U_a: (a, m); b_a: (a,); w: (a,).
    """
    B, L, m = v.shape
    a, r = W_a.shape
    if h.shape != (B, r):
        raise ValueError(f"h must be (B={B}, r={r}), got {tuple(h.shape)}")
    if U_a.shape != (a, m) or b_a.shape != (a,) or w.shape != (a,):
        raise ValueError(
            f"attention parameters must be W_a (a, r), U_a (a, m={m}), b_a (a,), w (a,) with a={a}; got "
            f"U_a {tuple(U_a.shape)}, b_a {tuple(b_a.shape)}, w {tuple(w.shape)}"
        )
    if mask.shape != (B, L):
        raise ValueError(f"mask must be (B={B}, L={L}), got {tuple(mask.shape)}")
    return attend(h @ W_a.T, v @ U_a.T + b_a, v, mask, w)


def attend(query: Tensor, keys: Tensor, v: Tensor, mask: Tensor, w: Tensor) -> tuple[Tensor, Tensor]:
    """The equation with its two projections already made (so a caller can cache ``keys`` per frame).

    Args:
        query: (B, a) ``W_a h_{t-1}``.
        keys: (B, L, a) ``U_a v_i + b_a``.
        v: (B, L, m) feature vectors; mask: (B, L); w: (a,).
    Returns:
        ``(phi (B, m), weights (B, L))``.
    """
    scores = torch.tanh(query.unsqueeze(1) + keys) @ w  # (B, L)
    weights = masked_softmax(scores, mask)  # (B, L)
    phi = (weights.unsqueeze(1) @ v).squeeze(1)  # (B, m)
    return phi, weights


class TemporalAttention(nn.Module):
    """Learnable parameters of :func:`temporal_attention`: ``W_a``, ``U_a``, ``b_a`` and ``w``."""

    def __init__(self, feature_dim: int, hidden_dim: int, attention_dim: int) -> None:
        super().__init__()
        if min(feature_dim, hidden_dim, attention_dim) < 1:
            raise ValueError(
                f"TemporalAttention sizes must be >= 1, got m={feature_dim}, r={hidden_dim}, a={attention_dim}"
            )
        self.W_a = nn.Parameter(torch.empty(attention_dim, hidden_dim))
        self.U_a = nn.Parameter(torch.empty(attention_dim, feature_dim))
        self.b_a = nn.Parameter(torch.zeros(attention_dim))
        self.w = nn.Parameter(torch.empty(attention_dim))
        nn.init.xavier_uniform_(self.W_a)
        nn.init.xavier_uniform_(self.U_a)
        nn.init.uniform_(self.w, -1.0 / attention_dim**0.5, 1.0 / attention_dim**0.5)

    def forward(self, h: Tensor, v: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
        """``(phi (B, m), weights (B, L))`` for ``h`` (B, r), ``v`` (B, L, m), ``mask`` (B, L)."""
        return temporal_attention(h, v, mask, self.W_a, self.U_a, self.b_a, self.w)

    def keys(self, v: Tensor) -> Tensor:
        """``U_a v + b_a`` for features ``v`` (..., m) -> (..., a): per frame, so it can be cached."""
        return v @ self.U_a.T + self.b_a

    def query(self, h: Tensor) -> Tensor:
        """``W_a h`` for hidden states ``h`` (B, r) -> (B, a)."""
        return h @ self.W_a.T
