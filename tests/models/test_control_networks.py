"""Control networks: shapes, the attention equation, masking, factories, incremental == full window."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from flight.observation import History
from models.control.attention import TemporalAttention, masked_softmax, temporal_attention
from models.control.incremental import IncrementalPolicy
from models.control.networks import (
    NETWORKS,
    DARQNConfig,
    DQNConfig,
    DRQNConfig,
    EncoderConfig,
    QOutput,
    count_parameters,
    default_config,
    make_network,
    network_config_from_dict,
    network_config_to_dict,
)

torch.set_num_threads(1)
NAMES = sorted(NETWORKS)


def window(
    B: int = 2, L: int = 10, valid: tuple[int, ...] = (10, 4), seed: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Frames (B, L, 84, 84) in [0.03, 1] with a prefix of padding (zeros, mask False) per row."""
    g = torch.Generator().manual_seed(seed)
    frames = torch.rand(B, L, 84, 84, generator=g) * 0.97 + 0.03
    mask = torch.zeros(B, L, dtype=torch.bool)
    for b, n in enumerate(valid):
        mask[b, L - n :] = True
    return frames * mask[..., None, None], mask


# ---- shapes, factory, sizes --------------------------------------------------------------------
@pytest.mark.parametrize("name", NAMES)
def test_output_shapes(name: str) -> None:
    torch.manual_seed(0)
    net = make_network(name)
    frames, mask = window()
    out = net(frames, mask)
    assert isinstance(out, QOutput)
    assert out.q.shape == (2, 3)
    assert torch.isfinite(out.q).all()
    if name == "darqn":
        assert out.attention is not None and out.attention.shape == (2, 10)
    else:
        assert out.attention is None
    if name in ("drqn", "darqn"):
        assert out.hidden is not None and out.hidden.shape == (2, net.config.lstm_hidden)
        assert net.window == 10
    else:
        assert out.hidden is None and net.window == 1


def test_factory_rejects_unknown_names_and_foreign_configs() -> None:
    with pytest.raises(ValueError, match="unknown network 'dqrn'"):
        make_network("dqrn")
    with pytest.raises(ValueError, match="takes a DRQNConfig"):
        make_network("drqn", DQNConfig())
    with pytest.raises(ValueError, match="unknown network"):
        default_config("ppo")


def test_shape_errors_say_what_is_wrong() -> None:
    net = make_network("darqn")
    with pytest.raises(ValueError, match=r"frames must be \(B, L, H, W\)"):
        net(torch.zeros(10, 84, 84), torch.ones(10, dtype=torch.bool))
    with pytest.raises(ValueError, match="mask must be"):
        net(torch.zeros(1, 10, 84, 84), torch.ones(1, 9, dtype=torch.bool))
    with pytest.raises(ValueError, match="84x84"):
        net(torch.zeros(1, 10, 64, 64), torch.ones(1, 10, dtype=torch.bool))
    with pytest.raises(ValueError, match="leave nothing"):
        EncoderConfig(obs_size=8)


def test_paper_encoder_and_parameter_counts() -> None:
    enc = EncoderConfig()
    assert enc.conv_output_side() == 7  # 84 -> 20 -> 9 -> 7
    conv = (32 * 1 * 64 + 32) + (64 * 32 * 16 + 64) + (64 * 64 * 9 + 64)
    fc = 64 * 7 * 7 * 512 + 512
    assert count_parameters(make_network("dqn")) == conv + fc + 512 * 3 + 3
    assert count_parameters(make_network("d3qn")) == conv + fc + (512 + 1) + (512 * 3 + 3)
    r = 128
    lstm = 4 * r * (512 + r) + 2 * 4 * r
    assert count_parameters(make_network("drqn")) == conv + fc + lstm + r * 3 + 3
    a, h = 128, 256
    attention = a * r + a * 512 + a + a
    assert count_parameters(make_network("darqn")) == conv + fc + lstm + attention + (512 * h + h) + (h * 3 + 3)


@pytest.mark.parametrize("name", NAMES)
def test_network_config_round_trip(name: str) -> None:
    cfg = default_config(name)
    assert network_config_from_dict(name, network_config_to_dict(cfg)) == cfg
    small = DARQNConfig(encoder=EncoderConfig(obs_size=10, conv_layers=((4, 3, 1),), feature_dim=8), lstm_hidden=4)
    assert network_config_from_dict("darqn", network_config_to_dict(small)) == small


# ---- what each network looks at ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["dqn", "d3qn"])
def test_feedforward_networks_see_only_the_newest_frame(name: str) -> None:
    torch.manual_seed(0)
    net = make_network(name).eval()
    frames, mask = window(valid=(10, 10))
    changed = frames.clone()
    changed[:, :-1] = torch.rand_like(changed[:, :-1])
    with torch.no_grad():
        assert torch.equal(net(frames, mask).q, net(changed, mask).q)


@pytest.mark.parametrize("name", ["drqn", "darqn"])
def test_recurrent_networks_remember_and_ignore_padding(name: str) -> None:
    torch.manual_seed(0)
    net = make_network(name).eval()
    frames, mask = window(valid=(10, 4))
    with torch.no_grad():
        base = net(frames, mask).q
        older = frames.clone()
        older[:, 6] = torch.rand(2, 84, 84)  # a valid older frame of both rows (row 1: its first valid one)
        assert (net(older, mask).q - base).abs().max() > 1e-6
        padding = frames.clone()
        padding[1, :6] = torch.rand(6, 84, 84)  # only row 1's padding slots
        out = net(padding, mask).q
    assert torch.allclose(out, base, atol=1e-6)


# ---- temporal attention --------------------------------------------------------------------------
def test_attention_weights_sum_to_one_and_respect_the_mask() -> None:
    torch.manual_seed(0)
    att = TemporalAttention(feature_dim=16, hidden_dim=8, attention_dim=5)
    h, v = torch.randn(4, 8), torch.randn(4, 10, 16)
    mask = torch.ones(4, 10, dtype=torch.bool)
    for b, n in enumerate((10, 7, 3, 1)):
        mask[b, : 10 - n] = False
    phi, w = att(h, v, mask)
    assert phi.shape == (4, 16) and w.shape == (4, 10)
    assert torch.allclose(w.sum(dim=1), torch.ones(4), atol=1e-6)
    assert (w[~mask] == 0).all()
    assert (w[mask] > 0).all()
    assert torch.allclose(w[3], torch.tensor([0.0] * 9 + [1.0]))
    assert torch.allclose(phi[3], v[3, -1], atol=1e-6)
    assert torch.allclose(phi, torch.einsum("bl,blm->bm", w, v), atol=1e-6)
    # the content of masked slots does not matter
    v2 = v.clone()
    v2[~mask] = 1e3
    phi2, w2 = att(h, v2, mask)
    assert torch.allclose(w2, w) and torch.allclose(phi2, phi, atol=1e-5)


def test_attention_equation_on_a_hand_made_case() -> None:
    """m = 2, r = 1, a = 2, L = 3, oldest slot padding: e_i = w^T tanh(W_a h + U_a v_i + b_a)."""
    W_a = torch.tensor([[1.0], [-1.0]])  # (a, r)
    U_a = torch.tensor([[1.0, 0.0], [0.0, 2.0]])  # (a, m)
    b_a = torch.tensor([0.0, 0.5])
    w = torch.tensor([1.0, -1.0])
    h = torch.tensor([[0.5]])
    v = torch.tensor([[[9.0, 9.0], [1.0, 0.0], [0.0, 1.0]]])
    mask = torch.tensor([[False, True, True]])
    phi, weights = temporal_attention(h, v, mask, W_a, U_a, b_a, w)
    # by hand: slot 1: tanh([0.5 + 1, -0.5 + 0 + 0.5]) = [tanh 1.5, 0]       -> e1 = tanh(1.5)
    #          slot 2: tanh([0.5 + 0, -0.5 + 2 + 0.5]) = [tanh 0.5, tanh 2]  -> e2 = tanh(0.5) - tanh(2)
    e1, e2 = math.tanh(1.5), math.tanh(0.5) - math.tanh(2.0)
    a1 = math.exp(e1) / (math.exp(e1) + math.exp(e2))
    a2 = 1.0 - a1
    assert weights[0].tolist() == pytest.approx([0.0, a1, a2], abs=1e-6)
    assert phi[0].tolist() == pytest.approx([a1, a2], abs=1e-6)  # a1 * (1, 0) + a2 * (0, 1)


def test_masked_softmax_never_gives_nan() -> None:
    s = torch.tensor([[1.0, 2.0], [3.0, -1.0]])
    w = masked_softmax(s, torch.tensor([[False, False], [True, False]]))
    assert torch.isfinite(w).all()
    assert w[1].tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match="same shape"):
        masked_softmax(s, torch.ones(2, 3, dtype=torch.bool))


def test_attention_parameter_shapes_are_checked() -> None:
    with pytest.raises(ValueError, match="h must be"):
        temporal_attention(torch.zeros(1, 3), torch.zeros(1, 4, 2), torch.ones(1, 4, dtype=torch.bool),
                           torch.zeros(2, 1), torch.zeros(2, 2), torch.zeros(2), torch.zeros(2))


# ---- incremental inference -----------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["torch", "onnxruntime"])
@pytest.mark.parametrize("name", NAMES)
def test_incremental_equals_full_window_forward(name: str, backend: str) -> None:
    """Two episodes (the second after reset), longer than L so the window slides: 1e-5 throughout,
    with the encoder in torch or traced into ONNX Runtime (what the plugin flies)."""
    torch.manual_seed(0)
    net = make_network(name).eval()
    policy = IncrementalPolicy(net, backend=backend)
    assert policy.backend == backend
    rng = np.random.default_rng(0)
    history = History(10)
    for episode_len in (23, 6):
        policy.reset()
        history.reset()
        for _ in range(episode_len):
            obs = rng.uniform(0.03, 1.0, (84, 84)).astype(np.float32)
            history.push(obs)
            inc = policy.step(obs)
            with torch.no_grad():
                full = net(torch.from_numpy(history.frames)[None], torch.from_numpy(history.mask)[None])
            assert torch.allclose(inc.q, full.q, atol=1e-5), (name, policy.steps)
            if full.attention is not None:
                assert inc.attention is not None
                assert torch.allclose(inc.attention, full.attention, atol=1e-5)
            if full.hidden is not None:
                assert inc.hidden is not None
                assert torch.allclose(inc.hidden, full.hidden, atol=1e-5)


def test_incremental_policy_acts_and_checks_its_input() -> None:
    policy = IncrementalPolicy(make_network("drqn", DRQNConfig(lstm_hidden=16)).eval())
    action = policy.act(np.full((84, 84), 0.5, dtype=np.float32))
    assert int(action) in (0, 1, 2)
    assert policy.steps == 1
    with pytest.raises(ValueError, match=r"\(84, 84\)"):
        policy.step(np.zeros((10, 84, 84), dtype=np.float32))
    with pytest.raises(ValueError, match="unknown inference backend 'gpu'"):
        IncrementalPolicy(make_network("dqn"), backend="gpu")
    with pytest.raises(ValueError, match="float32 networks on the CPU"):
        IncrementalPolicy(make_network("dqn").double(), backend="onnxruntime")


def test_incremental_policy_follows_training_updates() -> None:
    """The policy reads the live parameters: after an optimiser step it matches the new network."""
    torch.manual_seed(0)
    net = make_network("darqn")
    policy = IncrementalPolicy(net)
    frames, mask = window(B=1, valid=(10,))
    loss = net(frames, mask).q.sum()
    loss.backward()  # type: ignore[no-untyped-call]
    with torch.no_grad():
        for p in net.parameters():
            p -= 0.01 * p.grad  # type: ignore[operator]
    for i in range(10):
        out = policy.step(frames[0, i])
    with torch.no_grad():
        assert torch.allclose(out.q, net(frames, mask).q, atol=1e-5)
