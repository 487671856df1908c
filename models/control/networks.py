"""The four control networks of the paper (DQN, D3QN, DRQN, DARQN) and their incremental inference.

Every network takes ``frames`` (B, L, H, W) -- the last L observations, oldest first, as
:class:`flight.observation.History` stacks them -- and ``mask`` (B, L), True where a slot holds a real
observation (padding is a prefix, at the start of an episode; the newest slot is always valid), and
returns a :class:`QOutput`. All share the DQN encoder of Mnih et al. (conv 32@8x8/4, 64@4x4/2,
64@3x3/1, then FC 512 with ReLU), applied to each frame separately.

* ``dqn``: the newest frame only -> encoder -> linear Q (3). No memory: the paper's point.
* ``d3qn``: the newest frame only -> encoder -> dueling heads V (1) and A (3),
  ``Q = V + A - mean(A)`` (:func:`models.control.targets.dueling_aggregate`); trained with double-Q.
* ``drqn``: encoder on each of the L frames -> LSTM (r) over them -> linear Q from ``h_t``.
* ``darqn``: encoder gives ``v_i`` for each of the L frames; the LSTM over the frames before the newest
  gives ``h_{t-1}``; temporal attention (:mod:`models.control.attention`) gives the weights ``a_i`` and
  ``phi = sum a_i v_i``; then one FC with ReLU and a linear output -> Q. The paper's "single fully
  connected layer with ReLU that outputs Q" cannot end in a ReLU (Q is negative near a collision),
  so the ReLU layer is followed by a linear output layer.

Memory semantics (the same in training and in flight): a recurrent network is a function of the
window of the last L observations. Its LSTM starts from a zero state at the first valid observation
of the window (zero start on every window, as the "bootstrapped random updates" of DRQN); it does not
carry a state from beyond the window. That makes a stored sequence and the flying policy see exactly
the same thing, so no burn-in is needed, and :class:`IncrementalPolicy` can reproduce the full-window
forward exactly while paying one encoder pass and one batched LSTM step per new frame.

The paper gives the conv layers and the 84x84 input; the LSTM size r, attention size a and the FC
size of the DARQN head are ours (config fields below). No I/O in this module.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from flight.actions import Action
from flight.observation import HISTORY_LENGTH, OBS_SIZE
from models.control.attention import TemporalAttention, attend
from models.control.serde import from_dict, to_dict
from models.control.targets import dueling_aggregate
from models.onnx_runtime import OnnxModule, check_backend

N_ACTIONS = len(Action)
"""3: STRAIGHT, LEFT, RIGHT (the index contract of :mod:`flight.actions`)."""


class QOutput(NamedTuple):
    """What every network returns."""

    q: Tensor
    """(B, A) Q-values, in :class:`flight.actions.Action` order."""
    attention: Tensor | None
    """(B, L) temporal attention weights over the window, oldest first (DARQN only; else None)."""
    hidden: Tensor | None
    """(B, r) LSTM hidden state the Q-values used: ``h_t`` for DRQN, ``h_{t-1}`` for DARQN; else None."""


# ---- configs ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EncoderConfig:
    """The per-frame convolutional encoder (DQN's, Mnih et al. 2015)."""

    obs_size: int = OBS_SIZE
    """Side of the square input observation (pixels); 84 in the paper."""
    conv_layers: tuple[tuple[int, int, int], ...] = ((32, 8, 4), (64, 4, 2), (64, 3, 1))
    """(channels, kernel, stride) of each conv layer, each followed by ReLU (paper: 8x8, 4x4, 3x3)."""
    feature_dim: int = 512
    """m: size of the FC layer after the convs (ReLU), i.e. of each frame's feature vector ``v_i``."""

    def __post_init__(self) -> None:
        if not self.conv_layers:
            raise ValueError("EncoderConfig.conv_layers must name at least one layer")
        if self.feature_dim < 1:
            raise ValueError(f"EncoderConfig.feature_dim must be >= 1, got {self.feature_dim}")
        if self.conv_output_side() < 1:
            raise ValueError(f"EncoderConfig: conv_layers {self.conv_layers} leave nothing of a {self.obs_size} input")

    def conv_output_side(self) -> int:
        """Side of the last conv layer's output map (7 for the paper's 84x84)."""
        side = self.obs_size
        for _, k, s in self.conv_layers:
            side = (side - k) // s + 1
        return side


@dataclass(frozen=True)
class DQNConfig:
    """DQN: encoder on the newest frame -> linear Q."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The per-frame encoder."""
    n_actions: int = N_ACTIONS
    """Number of Q outputs (3)."""


@dataclass(frozen=True)
class D3QNConfig:
    """D3QN: encoder on the newest frame -> dueling value/advantage heads."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The per-frame encoder."""
    n_actions: int = N_ACTIONS
    """Number of Q outputs (3)."""


@dataclass(frozen=True)
class DRQNConfig:
    """DRQN: encoder on each of the last L frames -> LSTM -> linear Q."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The per-frame encoder."""
    lstm_hidden: int = 128
    """r: LSTM hidden size (not given in the paper; 128 keeps the recurrent step cheap at batch 1)."""
    history_length: int = HISTORY_LENGTH
    """L: frames in the window (paper: 10)."""
    n_actions: int = N_ACTIONS
    """Number of Q outputs (3)."""


@dataclass(frozen=True)
class DARQNConfig:
    """DARQN: encoder on each of the last L frames, LSTM, temporal attention, FC+ReLU -> Q."""

    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """The per-frame encoder; its ``feature_dim`` is m."""
    lstm_hidden: int = 128
    """r: LSTM hidden size (not given in the paper; 128 keeps the recurrent step cheap at batch 1)."""
    attention_dim: int = 128
    """a: attention size (not given in the paper)."""
    q_hidden: int = 256
    """Width of the FC+ReLU layer between the context ``phi`` and the linear Q output."""
    history_length: int = HISTORY_LENGTH
    """L: frames in the window (paper: 10)."""
    n_actions: int = N_ACTIONS
    """Number of Q outputs (3)."""


NetworkConfig = DQNConfig | D3QNConfig | DRQNConfig | DARQNConfig


# ---- building blocks ----------------------------------------------------------------------------
class Encoder(nn.Module):
    """(B, T, H, W) frames -> (B, T, m) features, each frame encoded on its own."""

    def __init__(self, config: EncoderConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        in_ch = 1
        for ch, k, s in config.conv_layers:
            layers += [nn.Conv2d(in_ch, ch, kernel_size=k, stride=s), nn.ReLU()]
            in_ch = ch
        # channels-last conv weights: oneDNN's faster kernels on CPU (~10 % per update, ~5 % at batch 1)
        # and cuDNN's on GPU; the layout is invisible to the state dict (torch's stubs lack memory_format)
        self.convs = nn.Sequential(*layers).to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        side = config.conv_output_side()
        self.fc = nn.Linear(in_ch * side * side, config.feature_dim)

    def forward(self, frames: Tensor) -> Tensor:
        if frames.dim() != 4:
            raise ValueError(f"Encoder expects frames (B, T, H, W), got shape {tuple(frames.shape)}")
        B, T, H, W = frames.shape
        n = self.config.obs_size
        if frames.shape[-2:] != (n, n):
            raise ValueError(f"Encoder expects {n}x{n} observations, got {H}x{W}")
        x = frames.reshape(B * T, 1, H, W).contiguous(memory_format=torch.channels_last)  # (B*T, 1, H, W)
        x = self.convs(x).contiguous().flatten(1)  # (B*T, C*h*w), flattened in NCHW order
        x = torch.relu(self.fc(x))  # (B*T, m)
        return x.reshape(B, T, -1)  # (B, T, m)


def _make_lstm_cell(input_dim: int, hidden: int) -> nn.LSTMCell:
    cell = nn.LSTMCell(input_dim, hidden)
    with torch.no_grad():  # forget-gate bias 1 (Jozefowicz et al. 2015); gates are ordered i, f, g, o
        cell.bias_ih[hidden : 2 * hidden].fill_(1.0)
        cell.bias_hh[hidden : 2 * hidden].zero_()
    return cell


def masked_lstm(cell: nn.LSTMCell, x: Tensor, mask: Tensor) -> Tensor:
    """Run ``cell`` over ``x`` (B, T, m) from a zero state; the state is reset to zero wherever ``mask``
    (B, T) is False, so a padding prefix is skipped exactly. Returns the last hidden state (B, r)
    (zeros when T == 0)."""
    B, T, _ = x.shape
    h = x.new_zeros(B, cell.hidden_size)
    c = x.new_zeros(B, cell.hidden_size)
    m = mask.to(x.dtype).unsqueeze(-1)  # (B, T, 1)
    for t in range(T):
        h, c = cell(x[:, t], (h, c))
        h = h * m[:, t]
        c = c * m[:, t]
    return h


def _check_inputs(frames: Tensor, mask: Tensor) -> None:
    if frames.dim() != 4:
        raise ValueError(f"frames must be (B, L, H, W), got shape {tuple(frames.shape)}")
    if mask.shape != frames.shape[:2]:
        raise ValueError(f"mask must be (B, L) = {tuple(frames.shape[:2])}, got {tuple(mask.shape)}")


# ---- the networks -------------------------------------------------------------------------------
class QNetwork(nn.Module, abc.ABC):
    """Common interface: ``encode`` per frame, ``head`` over a window of features, ``forward`` = both."""

    name: ClassVar[str]
    """Factory name (``dqn``, ``d3qn``, ``drqn``, ``darqn``)."""
    recurrent: ClassVar[bool]
    """True when the network looks at more than the newest frame."""
    config: Any
    encoder: Encoder

    @property
    def window(self) -> int:
        """Frames the network looks at (L for recurrent networks, 1 for DQN/D3QN)."""
        return 1

    def encode(self, frames: Tensor) -> Tensor:
        """(B, T, H, W) -> (B, T, m): one encoder pass per frame."""
        return self.encoder(frames)

    @abc.abstractmethod
    def head(self, features: Tensor, mask: Tensor) -> QOutput:
        """(B, L, m) features of a window, (B, L) mask -> :class:`QOutput` (each network defines it)."""

    def forward(self, frames: Tensor, mask: Tensor) -> QOutput:
        _check_inputs(frames, mask)
        if not self.recurrent:  # only the newest frame matters: encode that one alone
            frames, mask = frames[:, -1:], mask[:, -1:]
        return self.head(self.encode(frames), mask)


class DQN(QNetwork):
    """See the module docstring."""

    name = "dqn"
    recurrent = False

    def __init__(self, config: DQNConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = Encoder(config.encoder)
        self.q = nn.Linear(config.encoder.feature_dim, config.n_actions)

    def head(self, features: Tensor, mask: Tensor) -> QOutput:
        return QOutput(self.q(features[:, -1]), None, None)  # (B, A)


class D3QN(QNetwork):
    """See the module docstring."""

    name = "d3qn"
    recurrent = False

    def __init__(self, config: D3QNConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = Encoder(config.encoder)
        m = config.encoder.feature_dim
        self.value = nn.Linear(m, 1)
        self.advantage = nn.Linear(m, config.n_actions)

    def head(self, features: Tensor, mask: Tensor) -> QOutput:
        x = features[:, -1]  # (B, m)
        return QOutput(dueling_aggregate(self.value(x), self.advantage(x)), None, None)


class DRQN(QNetwork):
    """See the module docstring."""

    name = "drqn"
    recurrent = True

    def __init__(self, config: DRQNConfig) -> None:
        super().__init__()
        if config.history_length < 1 or config.lstm_hidden < 1:
            raise ValueError(f"DRQNConfig needs history_length, lstm_hidden >= 1, got {config}")
        self.config = config
        self.encoder = Encoder(config.encoder)
        self.lstm = _make_lstm_cell(config.encoder.feature_dim, config.lstm_hidden)
        self.q = nn.Linear(config.lstm_hidden, config.n_actions)

    @property
    def window(self) -> int:
        return int(self.config.history_length)

    def head(self, features: Tensor, mask: Tensor) -> QOutput:
        h = masked_lstm(self.lstm, features, mask)  # (B, r): h_t over the window
        return QOutput(self.q(h), None, h)


class DARQN(QNetwork):
    """See the module docstring."""

    name = "darqn"
    recurrent = True

    def __init__(self, config: DARQNConfig) -> None:
        super().__init__()
        if min(config.history_length, config.lstm_hidden, config.attention_dim, config.q_hidden) < 1:
            raise ValueError(f"DARQNConfig sizes must be >= 1, got {config}")
        self.config = config
        self.encoder = Encoder(config.encoder)
        m = config.encoder.feature_dim
        self.lstm = _make_lstm_cell(m, config.lstm_hidden)
        self.attention = TemporalAttention(m, config.lstm_hidden, config.attention_dim)
        self.fc = nn.Linear(m, config.q_hidden)
        self.q = nn.Linear(config.q_hidden, config.n_actions)

    @property
    def window(self) -> int:
        return int(self.config.history_length)

    def head(self, features: Tensor, mask: Tensor) -> QOutput:
        h_prev = masked_lstm(self.lstm, features[:, :-1], mask[:, :-1])  # (B, r): h_{t-1}
        return self.attend(h_prev, features, mask)

    def attend(self, h_prev: Tensor, features: Tensor, mask: Tensor) -> QOutput:
        """Attention with query ``h_prev`` (B, r) over ``features`` (B, L, m) -> Q."""
        phi, weights = self.attention(h_prev, features, mask)  # (B, m), (B, L)
        return QOutput(self.q_from_context(phi), weights, h_prev)

    def q_from_context(self, phi: Tensor) -> Tensor:
        """Context ``phi`` (B, m) -> FC + ReLU -> linear Q (B, A)."""
        return self.q(torch.relu(self.fc(phi)))


NETWORKS: dict[str, tuple[type[QNetwork], type]] = {
    "dqn": (DQN, DQNConfig),
    "d3qn": (D3QN, D3QNConfig),
    "drqn": (DRQN, DRQNConfig),
    "darqn": (DARQN, DARQNConfig),
}
"""Factory table: name -> (network class, config class)."""


def _lookup(name: str) -> tuple[type[QNetwork], type]:
    try:
        return NETWORKS[name]
    except KeyError:
        raise ValueError(f"unknown network {name!r}; choose one of {sorted(NETWORKS)}") from None


def default_config(name: str) -> NetworkConfig:
    """The default (paper-sized) config of network ``name``."""
    return _lookup(name)[1]()


def make_network(name: str, config: NetworkConfig | None = None) -> QNetwork:
    """Build network ``name`` (``dqn``, ``d3qn``, ``drqn``, ``darqn``); ValueError on an unknown name
    or a config of another network."""
    cls, cfg_cls = _lookup(name)
    cfg = cfg_cls() if config is None else config
    if not isinstance(cfg, cfg_cls):
        raise ValueError(f"network {name!r} takes a {cfg_cls.__name__}, got a {type(cfg).__name__}")
    return cls(cfg)


def network_config_to_dict(config: NetworkConfig) -> dict[str, Any]:
    """A network config as plain dicts (for checkpoints)."""
    return to_dict(config)


def network_config_from_dict(name: str, data: dict[str, Any]) -> NetworkConfig:
    """Inverse of :func:`network_config_to_dict` for network ``name``."""
    return from_dict(_lookup(name)[1], data)


def count_parameters(module: nn.Module) -> int:
    """Number of learnable parameters."""
    return sum(p.numel() for p in module.parameters())


# ---- incremental inference ----------------------------------------------------------------------
class IncrementalPolicy:
    """One network flying one episode at a time: one new observation per :meth:`step`.

    Keeps, across calls, the encoder features of the last L frames and the validity mask (as
    :class:`flight.observation.History` would), so each step costs one encoder pass. For the recurrent
    networks it also keeps a *bank* of LSTM states, row ``i`` started (from zero) at a different frame
    of the window, all advanced together by one batched LSTM step per new frame: the row that started
    at the window's first valid frame is exactly the zero-start state of the full-window forward, so
    :meth:`step` equals ``network(frames, mask)`` on the same history (to float rounding; the tests
    check 1e-5) at a cost of one encoder pass, one (L, 4r) LSTM step and, for DARQN, the attention over
    cached per-frame keys ``U_a v_i + b_a``. Satisfies :class:`flight.policy.Policy` (``reset``/``act``).

    With ``backend="torch"`` (the default) it reads the network's parameters on every call, so it stays
    valid while the network trains. ``backend="onnxruntime"`` runs the encoder pass (about half of a DARQN
    step in torch) as an ONNX Runtime session traced from the network at construction, ~2.5x faster at
    batch 1 (:mod:`models.onnx_runtime`): a frozen snapshot, for flying and evaluating, CPU float32 only,
    on one thread (a batch-1 step gains little from a second one and loses much when the cores are busy).
    """

    def __init__(self, network: QNetwork, backend: str = "torch") -> None:
        self.network = network
        p = next(network.parameters())
        self.device, self.dtype = p.device, p.dtype
        self.backend = check_backend(backend)
        self.L = network.window
        enc = network.config.encoder
        self.obs_size = int(enc.obs_size)
        self._m = int(enc.feature_dim)
        self._r = int(getattr(network.config, "lstm_hidden", 0))
        self._a = int(getattr(network.config, "attention_dim", 0))
        self._rows = self.L if isinstance(network, DRQN) else max(self.L - 1, 0)
        self._onnx_encoder: OnnxModule | None = None
        if backend == "onnxruntime":
            if self.device.type != "cpu" or self.dtype != torch.float32:
                raise ValueError(f"the onnxruntime backend runs float32 networks on the CPU, got {self.dtype} "
                                 f"on {self.device}; use backend='torch'")
            n = self.obs_size
            self._onnx_encoder = OnnxModule(network.encoder, [torch.zeros(1, 1, n, n)], threads=1,
                                            what=f"{network.name} encoder")
        self.reset()

    def reset(self) -> None:
        """Start an episode: empty window, zero LSTM states."""
        kw: dict[str, Any] = {"device": self.device, "dtype": self.dtype}
        self._t = 0
        self._features = torch.zeros(self.L, self._m, **kw)  # (L, m), oldest first
        self._keys = torch.zeros(self.L, self._a, **kw)  # (L, a), DARQN only
        self._mask = torch.zeros(self.L, dtype=torch.bool, device=self.device)  # (L,)
        self._h = torch.zeros(self._rows, self._r, **kw)  # (R, r): the last row started at the newest frame
        self._c = torch.zeros(self._rows, self._r, **kw)
        self._zero = torch.zeros(1, self._r, **kw)
        self._valid = torch.ones(1, 1, dtype=torch.bool, device=self.device)

    @property
    def steps(self) -> int:
        """Observations seen since :meth:`reset`."""
        return self._t

    def _as_frame(self, observation: npt.ArrayLike | Tensor) -> Tensor:
        if isinstance(observation, Tensor):
            x = observation.to(device=self.device, dtype=self.dtype)
        else:
            x = torch.from_numpy(np.ascontiguousarray(observation, dtype=np.float32)).to(self.device, self.dtype)
        n = self.obs_size
        if x.shape != (n, n):
            raise ValueError(f"IncrementalPolicy expects one ({n}, {n}) observation, got {tuple(x.shape)}")
        return x.reshape(1, 1, n, n)  # (B=1, T=1, H, W)

    def _advance_bank(self, v: Tensor) -> None:
        """Drop the oldest start, add a zero state starting now, advance every row by ``v`` (1, m)."""
        if self._rows == 0:
            return
        cell = self.network.lstm
        assert isinstance(cell, nn.LSTMCell)
        h = torch.cat([self._h[1:], self._zero])  # (R, r)
        c = torch.cat([self._c[1:], self._zero])
        x_gates = torch.addmm(cell.bias_ih + cell.bias_hh, v, cell.weight_ih.T)  # (1, 4r): same input for all rows
        gates = torch.addmm(x_gates, h, cell.weight_hh.T)  # (R, 4r), PyTorch's gate order i, f, g, o
        i, f, g, o = gates.chunk(4, dim=1)
        self._c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        self._h = torch.sigmoid(o) * torch.tanh(self._c)

    def _encode(self, frame: Tensor) -> Tensor:
        """(1, 1, H, W) -> (1, m): the one encoder pass of a step."""
        if self._onnx_encoder is not None:
            return torch.from_numpy(self._onnx_encoder(np.ascontiguousarray(frame.numpy()))[0])[:, 0]
        return self.network.encode(frame)[:, 0]

    def step(self, observation: npt.ArrayLike | Tensor) -> QOutput:
        """Push the newest observation (H, W) and return the Q-values (1, A) for the window."""
        net = self.network
        with torch.inference_mode():
            v = self._encode(self._as_frame(observation))  # (1, m)
            t = self._t
            self._t += 1
            if not net.recurrent:
                return net.head(v.unsqueeze(1), self._valid)
            self._features = torch.cat([self._features[1:], v])  # (L, m)
            self._mask = torch.cat([self._mask[1:], self._valid[0]])  # (L,)
            if isinstance(net, DARQN):
                self._keys = torch.cat([self._keys[1:], net.attention.keys(v)])  # (L, a)
                # h_{t-1}: the row started at the window's first valid frame, advanced up to frame t-1
                h_prev = self._zero if t == 0 else self._h[max(self.L - 1 - t, 0)].unsqueeze(0)  # (1, r)
                phi, weights = attend(
                    net.attention.query(h_prev),
                    self._keys.unsqueeze(0),
                    self._features.unsqueeze(0),
                    self._mask.unsqueeze(0),
                    net.attention.w,
                )
                self._advance_bank(v)
                return QOutput(net.q_from_context(phi), weights, h_prev)
            self._advance_bank(v)
            h_t = self._h[max(self.L - 1 - t, 0)].unsqueeze(0)  # (1, r): h_t of the row started at the window
            return QOutput(net.q(h_t), None, h_t)  # type: ignore[operator]

    def act(self, observation: npt.ArrayLike | Tensor) -> Action:
        """Greedy action for the newest observation (advances the state like :meth:`step`)."""
        return Action(int(self.step(observation).q.argmax(dim=-1).item()))
