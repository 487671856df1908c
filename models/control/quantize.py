"""Int8 weights for the encoder's big layer, for faster batch-1 inference on CPU (opt-in).

Why: at batch 1 the encoder's 3136 -> 512 layer is the largest cost of a control step. It streams
6.4 MB of fp32 weights per frame, more than a core's L2 cache, so it is bound by memory bandwidth
(~250-390 us of DARQN's ~1.1 ms step on this machine). Stored as int8, one scale per output row
(symmetric, per-channel weight-only quantisation), the same layer reads 1.6 MB and runs ~3-4x faster
through PyTorch's CPU weight-only int8 kernel. The activations go through it in bf16.

The price is rounding: each weight moves by at most half its row's scale, and the layer's output by
~1e-3-1e-2, so a Q-value tie can flip. :func:`action_agreement` measures how often the chosen action
is the same as with fp32 weights on the same observations; the tests hold the shipped networks to it.
Training and the published evaluation use fp32; this is an inference option only.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor, nn

from models.control.networks import QNetwork

INT8_MAX = 127


def quantize_rows(weight: Tensor) -> tuple[Tensor, Tensor]:
    """Symmetric per-row int8: ``weight ~= q * scale[:, None]`` with ``|q| <= 127``.

    A row of zeros gets scale 1 (any scale represents it exactly), so no division by zero.
    """
    if weight.dim() != 2:
        raise ValueError(f"quantize_rows expects a 2-D weight (out, in), got shape {tuple(weight.shape)}")
    w = weight.detach().float()
    amax = w.abs().amax(dim=1)
    scale = torch.where(amax > 0, amax / INT8_MAX, torch.ones_like(amax))
    q = torch.round(w / scale[:, None]).clamp(-INT8_MAX, INT8_MAX).to(torch.int8)
    return q.contiguous(), scale


class Int8Linear(nn.Module):
    """``nn.Linear`` with int8 weights (one scale per output) and fp32 bias; inference only.

    Weights are buffers, not parameters: nothing here trains, and the module's state dict holds
    the int8 tensor, so it is never mistaken for a float checkpoint.
    """

    weight_int8: Tensor
    scale_bf16: Tensor
    bias: Tensor

    def __init__(self, linear: nn.Linear) -> None:
        super().__init__()
        q, scale = quantize_rows(linear.weight)
        self.in_features, self.out_features = linear.in_features, linear.out_features
        self.register_buffer("weight_int8", q)
        self.register_buffer("scale_bf16", scale.to(torch.bfloat16))
        bias = linear.bias.detach().float() if linear.bias is not None else torch.zeros(linear.out_features)
        self.register_buffer("bias", bias.clone())

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[-1] != self.in_features:
            raise ValueError(f"Int8Linear expects {self.in_features} input features, got {x.shape[-1]}")
        flat = x.reshape(-1, self.in_features).to(torch.bfloat16)
        y = torch._weight_int8pack_mm(flat, self.weight_int8, self.scale_bf16)  # (N, out), bf16
        return (y.float() + self.bias).reshape(*x.shape[:-1], self.out_features)


def int8_supported() -> bool:
    """Whether this PyTorch build has the CPU weight-only int8 kernel the layer needs."""
    return hasattr(torch, "_weight_int8pack_mm")


def quantize_for_inference(network: QNetwork) -> QNetwork:
    """A copy of ``network`` (on CPU, eval mode) whose encoder's fully connected layer holds int8 weights.

    The original is not changed. Raises ``RuntimeError`` where the kernel is missing, so a caller that
    asked for int8 learns it instead of silently flying fp32.
    """
    if not int8_supported():
        raise RuntimeError(f"int8 inference needs torch._weight_int8pack_mm, absent in torch {torch.__version__}")
    quantized = copy.deepcopy(network).cpu().eval()
    fc = quantized.encoder.fc
    if not isinstance(fc, nn.Linear):
        raise TypeError(f"the encoder's fc is a {type(fc).__name__}, not an nn.Linear: already quantised?")
    quantized.encoder.fc = Int8Linear(fc)  # type: ignore[assignment]  # same call signature, fewer bytes
    return quantized


def action_agreement(reference: Tensor, candidate: Tensor) -> float:
    """Fraction of rows whose argmax (the greedy action) is the same in both (N, A) Q-value tensors."""
    if reference.shape != candidate.shape or reference.dim() != 2 or reference.shape[0] == 0:
        raise ValueError(
            f"action_agreement expects two equal non-empty (N, A) tensors, got {tuple(reference.shape)}"
            f" and {tuple(candidate.shape)}"
        )
    return float((reference.argmax(dim=1) == candidate.argmax(dim=1)).float().mean())
