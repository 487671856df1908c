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
the same thing, so no burn-in is needed, and :class:`models.control.incremental.IncrementalPolicy` can
reproduce the full-window forward exactly while paying one encoder pass and one batched LSTM step per
new frame.

The paper gives the conv layers and the 84x84 input; the LSTM size r, attention size a and the FC
size of the DARQN head are ours (config fields below). No I/O in this module.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import torch
from torch import Tensor, nn

from flight.actions import Action
from flight.observation import HISTORY_LENGTH, OBS_SIZE
from models.control.attention import TemporalAttention
from models.control.serde import from_dict, to_dict
from models.control.targets import dueling_aggregate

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
