"""The learner: online and target Q-networks, Adam, and one TD update on a replay batch, with the recurrent
networks' windows cut from one encoder pass per frame (:func:`window_q`)."""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor

from models.control.networks import QNetwork
from models.control.replay import ReplayBuffer, ReplaySamples, decode_frames
from models.control.targets import TARGET_KINDS, td_loss, td_target
from models.control.train_config import TrainConfig


def window_q(net: QNetwork, features: Tensor, mask: Tensor, window: int) -> Tensor:
    """Q for every window of ``window`` consecutive frames: features (n, T, m), mask (n, T) -> (n, T-L+1, A).

    The features were computed once per frame; the windows are views into them (``unfold``).
    """
    n, T, m = features.shape
    W = T - window + 1
    if W < 1:
        raise ValueError(f"window_q needs at least {window} frames, got {T}")
    if not net.recurrent:
        return net.head(features.reshape(n * T, 1, m), mask.reshape(n * T, 1)).q.reshape(n, T, -1)
    fw = features.unfold(1, window, 1).permute(0, 1, 3, 2).reshape(n * W, window, m)  # (n*W, L, m)
    mw = mask.unfold(1, window, 1).reshape(n * W, window)  # (n*W, L)
    return net.head(fw, mw).q.reshape(n, W, -1)  # (n, W, A)


class UpdateStats(NamedTuple):
    """Detached statistics of one update (tensors, so no device sync is forced)."""

    loss: Tensor
    q_mean: Tensor


class Learner:
    """Online and target networks, Adam, and the TD update on replay samples."""

    def __init__(self, network: QNetwork, config: TrainConfig, device: torch.device) -> None:
        self.config = config
        self.device = device
        self.online = network.to(device)
        self.target = copy.deepcopy(self.online).eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        # the fused kernel (CPU and CUDA) is the same Adam, ~6x faster than the per-tensor loop on CPU
        fused = device.type in ("cpu", "cuda")
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.learning_rate, fused=fused)
        self.updates = 0
        self.kind = TARGET_KINDS[network.name]
        self.window = network.window
        self.seq_targets = config.seq_targets if network.recurrent else 1

    @property
    def sequences_per_batch(self) -> int:
        """Stored sequences sampled per update."""
        return self.config.batch_size // self.seq_targets

    def sample(self, replay: ReplayBuffer, rng: np.random.Generator) -> ReplaySamples:
        """One batch from the replay for this learner's window and sequence length."""
        return replay.sample(self.sequences_per_batch, self.window, self.seq_targets, rng)

    def update(self, s: ReplaySamples) -> UpdateStats:
        """One Adam step on the batch; syncs the target network every ``target_sync_every`` updates."""
        dev, L = self.device, self.window
        K = s.actions.shape[1]
        frames = decode_frames(torch.from_numpy(s.frames).to(dev))  # (n, L+K, H, W)
        fmask = torch.from_numpy(s.frame_mask).to(dev)  # (n, L+K)
        actions = torch.from_numpy(s.actions).to(dev)  # (n, K)
        rewards = torch.from_numpy(s.rewards).to(dev)
        terminated = torch.from_numpy(s.terminated).to(dev)
        tmask = torch.from_numpy(s.target_mask).to(dev)
        # online: one encoder pass per frame; windows ending at frames L-1 .. L+K-2 (states) and, for
        # double-Q, L .. L+K-1 (next states)
        n_online = L + K if self.kind == "double" else L + K - 1
        feats = self.online.encode(frames[:, :n_online])  # (n, n_online, m)
        q = window_q(self.online, feats, fmask[:, :n_online], L)  # (n, K or K+1, A)
        q_taken = q[:, :K].gather(-1, actions.unsqueeze(-1)).squeeze(-1)  # (n, K)
        with torch.no_grad():
            tfeats = self.target.encode(frames[:, 1:])  # (n, L+K-1, m)
            next_target = window_q(self.target, tfeats, fmask[:, 1:], L)  # (n, K, A)
            next_online = q[:, 1:].detach() if self.kind == "double" else next_target
            y = td_target(self.kind, rewards, terminated, next_online, next_target, self.config.gamma)
        loss = td_loss(q_taken, y, self.config.loss, tmask)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.online.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.config.target_sync_every == 0:
            self.sync_target()
        return UpdateStats(loss.detach(), q_taken.detach().mean())

    def sync_target(self) -> None:
        """Copy the online weights into the target network."""
        self.target.load_state_dict(self.online.state_dict())
