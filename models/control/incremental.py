"""Incremental inference: a network flying one episode, one new observation per step.

:class:`StepGraph` is one step as a pure function of the state tensors (the encoder features of the
last L frames, their attention keys, the validity mask and a bank of LSTM states), so the same code
runs in PyTorch or, traced once, as a single ONNX Runtime call (:mod:`models.onnx_runtime`).
:class:`IncrementalPolicy` holds the state between steps and picks the backend.

The LSTM bank: row ``i`` started (from zero) at a different frame of the window, all advanced
together by one batched LSTM step per new frame; the row that started at the window's first valid
frame is exactly the zero-start state of the full-window forward (the memory semantics of
:mod:`models.control.networks`), so a step equals ``network(frames, mask)`` on the same history (to
float rounding; the tests check 1e-5) at a cost of one encoder pass, one (R, 4r) LSTM step and, for
DARQN, the attention over cached per-frame keys ``U_a v_i + b_a``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn

from flight.actions import Action
from models.control.attention import attend
from models.control.networks import DARQN, DRQN, QNetwork, QOutput
from models.onnx_runtime import OnnxModule, check_backend


class StepGraph(nn.Module):
    """One incremental step of ``network`` (see the module docstring), traceable.

    ``forward(frame (1, 1, n, n), features (L, m), keys (L, a), mask (L,) bool, h (R, r), c (R, r),
    row (1,) int64)`` returns ``(q (1, A), attention (1, L), hidden (1, r), features', keys', mask',
    h', c')``. ``row`` picks the bank row that is the query or output state (R means "the zero
    state", the first step of an episode). Outputs a network does not have are zeros of their shape.
    """

    def __init__(self, network: QNetwork) -> None:
        super().__init__()
        self.network = network
        self.window = network.window
        self.hidden_size = int(getattr(network.config, "lstm_hidden", 0))

    def _advance_bank(self, v: Tensor, h: Tensor, c: Tensor) -> tuple[Tensor, Tensor]:
        """Drop the oldest start, add a zero state starting now, advance every row by ``v`` (1, m)."""
        if h.shape[0] == 0:
            return h, c
        cell = self.network.lstm
        assert isinstance(cell, nn.LSTMCell)
        zero = v.new_zeros(1, self.hidden_size)
        h = torch.cat([h[1:], zero])  # (R, r)
        c = torch.cat([c[1:], zero])
        x_gates = torch.addmm(cell.bias_ih + cell.bias_hh, v, cell.weight_ih.T)  # (1, 4r): same input for all rows
        gates = torch.addmm(x_gates, h, cell.weight_hh.T)  # (R, 4r), PyTorch's gate order i, f, g, o
        i, f, g, o = gates.chunk(4, dim=1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c

    def forward(
        self, frame: Tensor, features: Tensor, keys: Tensor, mask: Tensor, h: Tensor, c: Tensor, row: Tensor
    ) -> tuple[Tensor, ...]:
        net = self.network
        v = net.encode(frame)[:, 0]  # (1, m)
        if not net.recurrent:
            out = net.head(v.unsqueeze(1), torch.ones((1, 1), dtype=torch.bool))  # the newest frame only
            return out.q, v.new_zeros(1, self.window), v.new_zeros(1, self.hidden_size), features, keys, mask, h, c
        features = torch.cat([features[1:], v])  # (L, m)
        mask = torch.cat([mask[1:], torch.ones_like(mask[:1])])  # (L,)
        if isinstance(net, DARQN):
            keys = torch.cat([keys[1:], net.attention.keys(v)])  # (L, a)
            # h_{t-1}: the row started at the window's first valid frame, advanced up to frame t-1
            h_prev = torch.cat([h, v.new_zeros(1, self.hidden_size)]).index_select(0, row)  # (1, r)
            phi, weights = attend(net.attention.query(h_prev), keys.unsqueeze(0), features.unsqueeze(0),
                                  mask.unsqueeze(0), net.attention.w)
            h, c = self._advance_bank(v, h, c)
            return net.q_from_context(phi), weights, h_prev, features, keys, mask, h, c
        h, c = self._advance_bank(v, h, c)
        h_t = h.index_select(0, row)  # (1, r): h_t of the row started at the window's first valid frame
        return net.q(h_t), v.new_zeros(1, self.window), h_t, features, keys, mask, h, c  # type: ignore[operator]


class IncrementalPolicy:
    """One network flying one episode at a time: one new observation per :meth:`step`.

    Keeps, across calls, the state :class:`StepGraph` reads and writes, so each step costs one encoder
    pass (see the module docstring). Satisfies :class:`flight.policy.Policy` (``reset``/``act``).

    With ``backend="torch"`` (the default) it reads the network's parameters on every call, so it stays
    valid while the network trains. ``backend="onnxruntime"`` traces the whole step into one ONNX
    Runtime session at construction, ~1.5-2x faster at batch 1 (:mod:`models.onnx_runtime`): a frozen
    snapshot, for flying and evaluating, CPU float32 only, on one thread (a batch-1 step gains little
    from a second one and loses much when the cores are busy).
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
        self._rows = self.L if isinstance(network, DRQN) else max(self.L - 1, 0) if network.recurrent else 0
        self._graph = StepGraph(network)
        # the bank row StepGraph reads at step t, for t = 0..L (it stays put from there on)
        self._rows_by_step = [self._row(t) for t in range(self.L + 1)]
        self.reset()
        self._onnx: OnnxModule | None = None
        if backend == "onnxruntime":
            if self.device.type != "cpu" or self.dtype != torch.float32:
                raise ValueError(f"the onnxruntime backend runs float32 networks on the CPU, got {self.dtype} "
                                 f"on {self.device}; use backend='torch'")
            example = [torch.zeros(1, 1, self.obs_size, self.obs_size), *self._state, self._rows_by_step[1]]
            self._onnx = OnnxModule(self._graph, example, threads=1, what=f"{network.name} step")

    def reset(self) -> None:
        """Start an episode: empty window, zero LSTM states."""
        self._t = 0
        self._state: list[Tensor] = self.zero_state()

    @property
    def steps(self) -> int:
        """Observations seen since :meth:`reset`."""
        return self._t

    @property
    def graph(self) -> StepGraph:
        """The step this policy runs (what :mod:`models.exported.export` traces into a file)."""
        return self._graph

    @property
    def rows_by_step(self) -> list[Tensor]:
        """The bank row :class:`StepGraph` reads at step ``t``, for ``t = 0 .. L`` (it stays put from ``L`` on)."""
        return list(self._rows_by_step)

    def zero_state(self) -> list[Tensor]:
        """The state of a new episode: features (L, m), keys (L, a), mask (L,), h (R, r), c (R, r), as
        :meth:`reset` sets it."""
        kw: dict[str, Any] = {"device": self.device, "dtype": self.dtype}
        return [
            torch.zeros(self.L, self._m, **kw),  # features (L, m), oldest first
            torch.zeros(self.L, self._a, **kw),  # attention keys (L, a), DARQN only
            torch.zeros(self.L, dtype=torch.bool, device=self.device),  # mask (L,)
            torch.zeros(self._rows, self._r, **kw),  # h (R, r): the last row started at the newest frame
            torch.zeros(self._rows, self._r, **kw),  # c (R, r)
        ]

    def _row(self, t: int) -> Tensor:
        """The bank row :class:`StepGraph` reads at step ``t`` (``R``: the zero state)."""
        if isinstance(self.network, DARQN):  # h_{t-1}, read before the bank advances
            row = self._rows if t == 0 else max(self.L - 1 - t, 0)
        else:  # DRQN: h_t, read after; unused by DQN/D3QN
            row = max(self.L - 1 - t, 0)
        return torch.tensor([row], dtype=torch.int64, device=self.device)

    def _as_frame(self, observation: npt.ArrayLike | Tensor) -> Tensor:
        if isinstance(observation, Tensor):
            x = observation.to(device=self.device, dtype=self.dtype)
        else:
            x = torch.from_numpy(np.ascontiguousarray(observation, dtype=np.float32)).to(self.device, self.dtype)
        n = self.obs_size
        if x.shape != (n, n):
            raise ValueError(f"IncrementalPolicy expects one ({n}, {n}) observation, got {tuple(x.shape)}")
        return x.reshape(1, 1, n, n)  # (B=1, T=1, H, W)

    def step(self, observation: npt.ArrayLike | Tensor) -> QOutput:
        """Push the newest observation (H, W) and return the Q-values (1, A) for the window."""
        net = self.network
        with torch.inference_mode():
            inputs = [self._as_frame(observation), *self._state, self._rows_by_step[min(self._t, self.L)]]
            if self._onnx is not None:
                arrays = self._onnx(*(np.ascontiguousarray(x.numpy()) for x in inputs))
                out = [torch.from_numpy(a) for a in arrays]
            else:
                out = list(self._graph(*inputs))
            self._t += 1
            q, weights, hidden = out[:3]
            self._state = out[3:]
            if not net.recurrent:
                return QOutput(q, None, None)
            return QOutput(q, weights if isinstance(net, DARQN) else None, hidden)

    def act(self, observation: npt.ArrayLike | Tensor) -> Action:
        """Greedy action for the newest observation (advances the state like :meth:`step`)."""
        return Action(int(self.step(observation).q.argmax(dim=-1).item()))
