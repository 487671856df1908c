"""models.onnx_runtime: a traced module run by ONNX Runtime equals torch, and rejects wrong inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from models.onnx_runtime import OnnxModule, check_backend


def _net() -> nn.Module:
    torch.manual_seed(0)
    layers = [nn.Conv2d(1, 4, 3, stride=2), nn.BatchNorm2d(4), nn.ReLU(), nn.Flatten(), nn.Linear(4 * 7 * 7, 5)]
    return nn.Sequential(*layers)


def test_outputs_equal_torch_and_the_module_keeps_its_mode() -> None:
    net = _net().train()
    x = torch.rand(2, 1, 16, 16)
    ort_net = OnnxModule(net, [x], threads=1, what="tiny net")
    assert net.training  # traced in eval mode, then restored
    net.eval()
    for seed in range(3):
        xi = torch.rand(2, 1, 16, 16, generator=torch.Generator().manual_seed(seed))
        with torch.no_grad():
            want = net(xi).numpy()
        (got,) = ort_net(xi.numpy())
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_wrong_inputs_name_what_was_wrong() -> None:
    ort_net = OnnxModule(_net(), [torch.rand(1, 1, 16, 16)], what="tiny net")
    with pytest.raises(ValueError, match=r"tiny net: expected a float32 input of shape \(1, 1, 16, 16\)"):
        ort_net(np.zeros((1, 1, 17, 16), np.float32))
    with pytest.raises(ValueError, match="float32"):
        ort_net(np.zeros((1, 1, 16, 16), np.float64))
    with pytest.raises(ValueError, match="expected 1 inputs, got 2"):
        ort_net(np.zeros((1, 1, 16, 16), np.float32), np.zeros((1, 1, 16, 16), np.float32))
    with pytest.raises(ValueError, match="threads must be >= 1"):
        OnnxModule(_net(), [torch.rand(1, 1, 16, 16)], threads=0)
    with pytest.raises(ValueError, match="unknown inference backend"):
        check_backend("cuda")
