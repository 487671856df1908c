"""Int8 inference of the control networks: the rounding bound, the layer, and the shipped networks' actions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch import nn

from gcs_plugin.controllers import make_controller, shipped_weights
from models.control.incremental import IncrementalPolicy
from models.control.networks import make_network
from models.control.quantize import (
    Int8Linear,
    action_agreement,
    int8_supported,
    quantize_for_inference,
    quantize_rows,
)
from models.control.trainer import load_policy
from uav_oa.cli import main

pytestmark = pytest.mark.skipif(not int8_supported(), reason="this torch has no CPU weight-only int8 kernel")


def test_quantize_rows_rounds_each_weight_within_half_its_row_scale() -> None:
    torch.manual_seed(0)
    w = torch.randn(16, 40) * torch.linspace(0.01, 3.0, 16)[:, None]  # rows of very different ranges
    q, scale = quantize_rows(w)
    assert q.dtype == torch.int8 and scale.shape == (16,)
    assert int(q.abs().max()) == 127  # each row's largest weight uses the full range
    err = (q.float() * scale[:, None] - w).abs()
    assert bool((err <= scale[:, None] / 2 + 1e-7).all())


def test_quantize_rows_zero_row_and_bad_shape() -> None:
    w = torch.zeros(3, 5)
    w[1] = torch.tensor([1.0, -2.0, 0.5, 0.0, 4.0])
    q, scale = quantize_rows(w)
    assert torch.equal(q[0], torch.zeros(5, dtype=torch.int8)) and float(scale[0]) == 1.0
    assert torch.allclose(q[1].float() * scale[1], w[1], atol=float(scale[1]) / 2)
    with pytest.raises(ValueError, match="2-D weight"):
        quantize_rows(torch.zeros(4))


def test_int8_linear_matches_linear_to_rounding() -> None:
    torch.manual_seed(1)
    lin = nn.Linear(3136, 512)
    x = torch.rand(5, 3136)
    layer = Int8Linear(lin)
    with torch.no_grad():
        ref, got = lin(x), layer(x)
    assert got.shape == ref.shape and got.dtype == torch.float32
    rel = float((got - ref).abs().max() / ref.abs().max())
    assert rel < 2e-2, rel
    assert [n for n, _ in layer.named_parameters()] == []  # nothing to train
    with pytest.raises(ValueError, match="3136 input features"):
        layer(torch.rand(2, 100))


def test_quantize_for_inference_copies_and_refuses_twice() -> None:
    net = make_network("darqn")
    before = net.encoder.fc.weight.detach().clone()
    quant = quantize_for_inference(net)
    assert isinstance(quant.encoder.fc, Int8Linear)
    assert isinstance(net.encoder.fc, nn.Linear) and torch.equal(net.encoder.fc.weight, before)
    with pytest.raises(TypeError, match="already quantised"):
        quantize_for_inference(quant)


def test_action_agreement_counts_argmax_matches() -> None:
    a = torch.tensor([[1.0, 0.0, 0.0], [0.0, 2.0, 1.0], [0.0, 0.0, 1.0], [3.0, 1.0, 2.0]])
    b = torch.tensor([[0.9, 0.1, 0.0], [0.0, 1.0, 2.0], [0.1, 0.0, 1.0], [3.0, 1.0, 2.0]])
    assert action_agreement(a, b) == 0.75
    with pytest.raises(ValueError, match=r"equal non-empty \(N, A\)"):
        action_agreement(a, b[:2])


def _fly_both(name: str, world: str, steps: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Fly the shipped fp32 network in ``world`` with noisy depth; feed its int8 copy the same observations.

    Returns the Q-values of both (N, 3) and the int8 attention error (DARQN) or an empty tensor.
    """
    from sim.env import EnvConfig, UavOAEnv
    from sim.wrappers import DepthNoise

    net = load_policy(shipped_weights(name), algo=name)
    fp32, int8 = IncrementalPolicy(net), IncrementalPolicy(quantize_for_inference(net))
    env = DepthNoise(UavOAEnv(world, EnvConfig(max_episode_steps=steps)))
    q_ref, q_int8, att_err = [], [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        a, b = fp32.step(obs), int8.step(obs)
        q_ref.append(a.q[0])
        q_int8.append(b.q[0])
        if a.attention is not None:
            att_err.append((a.attention - b.attention).abs().max())
        obs, _, terminated, truncated, _ = env.step(int(a.q.argmax()))
        if terminated or truncated:
            obs, _ = env.reset()
            fp32.reset()
            int8.reset()
    return torch.stack(q_ref), torch.stack(q_int8), torch.stack(att_err) if att_err else torch.zeros(0)


@pytest.mark.parametrize("name", ["darqn", "dqn"])
def test_shipped_networks_choose_the_same_actions_in_int8(name: str) -> None:
    """Along a real noisy-depth flight (a training world), int8 picks fp32's action on >= 97 % of steps."""
    q_ref, q_int8, att_err = _fly_both(name, "Train-10", steps=300, seed=3)
    agreement = action_agreement(q_ref, q_int8)
    assert agreement >= 0.97, agreement
    assert float((q_ref - q_int8).abs().max()) < 0.05 * float(q_ref.abs().max())
    if name == "darqn":
        assert float(att_err.max()) < 0.05


def test_int8_controller_and_a_clear_error_where_the_kernel_is_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    ctl = make_controller("darqn", int8=True)
    frames = np.random.default_rng(0).random((10, 84, 84), dtype=np.float32)
    decision = ctl.decide(frames, np.ones(10, dtype=bool))
    assert decision.q_values is not None and decision.attention is not None
    assert abs(float(decision.attention.sum()) - 1.0) < 1e-3
    monkeypatch.delattr(torch, "_weight_int8pack_mm")
    from gcs_plugin.errors import PluginError

    with pytest.raises(PluginError, match="--int8: int8 inference needs"):
        make_controller("darqn", int8=True)


def test_bench_control_json_contract(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "control", "--steps", "3", "--rounds", "1", "--updates", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    nets = {"dqn", "d3qn", "drqn", "darqn"}
    for key in ("inference_hz", "updates_per_s", "inference_hz_int8", "inference_hz_torch"):
        assert set(out[key]) == nets and all(v > 0 for v in out[key].values()), key
    assert out["backend"] == "onnxruntime"
    assert out["baseline"]["darqn_int8_speedup"] > 0
    assert out["baseline"]["darqn_onnxruntime_speedup"] == pytest.approx(
        out["inference_hz"]["darqn"] / out["inference_hz_torch"]["darqn"], rel=0.02)
