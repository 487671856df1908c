"""The shipped exports (``models/weights/*.onnx`` and ``manifest.json``) are the shipped ``.pt`` files: the hash of
each checkpoint they were made from, each file's own hash, and the same outputs (depth to 1e-4 m, Q-values to 1e-5,
on the frames of the in-memory ONNX tests; Q-values against PyTorch eager to 1e-5 of their scale, see below) and
the same action on every step of a 300-step flight.

A retrained ``.pt`` without a new export fails here: `uav-oa export onnx models/weights` makes them again.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from flight.actions import Action
from flight.camera import CameraModel
from flight.commands import CommandConfig
from flight.observation import ObservationConfig
from models.control.checkpoints import load_policy
from models.control.incremental import IncrementalPolicy
from models.depth.estimator import DepthEstimator
from models.exported.export import q_tolerance
from models.exported.manifest import DEPTH, KEYS, MANIFEST_NAME, NETWORK_KEYS, read_manifest, sha256_file
from models.exported.runtime import ExportedDepth, ExportedPolicy
from models.shipped import DEPTH_NAME, EXPORTS_DIR, shipped_weights
from sim.env import UavOAEnv

torch.set_num_threads(1)
POLICIES = ("darqn", "drqn", "d3qn", "dqn")


def test_each_export_names_its_shipped_checkpoint_and_its_own_hash() -> None:
    manifest = read_manifest(EXPORTS_DIR)  # checks every file's sha256 against the manifest
    assert sorted(manifest.networks) == sorted((DEPTH, *POLICIES))
    for name, entry in manifest.networks.items():
        source = shipped_weights(DEPTH_NAME if name == DEPTH else name)
        assert entry.source_sha256 == sha256_file(source), f"{name}: exported from another {source.name}"
        assert entry.sha256 == sha256_file(EXPORTS_DIR / entry.file)
    raw = json.loads((EXPORTS_DIR / MANIFEST_NAME).read_text())
    assert sorted(raw) == sorted(KEYS) and all(sorted(n) == sorted(NETWORK_KEYS) for n in raw["networks"].values())
    assert manifest.camera == CameraModel() and manifest.actions == tuple(a.name for a in Action)
    assert manifest.decision_period_s == CommandConfig().decision_period_s
    obs = ObservationConfig()
    assert manifest.normalisation["observation"] == {"size": obs.size, "min_depth_m": obs.min_depth_m,
                                                     "max_depth_m": obs.max_depth_m}


def test_the_depth_export_gives_the_checkpoints_depth() -> None:
    """1e-4 m of the shipped depth_g.pt in PyTorch eager and of today's path for it (traced in memory)."""
    exported = ExportedDepth(read_manifest(EXPORTS_DIR), threads=1)
    eager, in_memory = DepthEstimator.load(None, backend="torch"), DepthEstimator.load(None, threads=1)
    frames = np.random.default_rng(1).integers(0, 256, (3, 240, 320, 3), dtype=np.uint8)
    for frame in frames:
        got = exported.predict(frame)
        for reference in (eager, in_memory):
            diff = float(np.abs(got - reference.predict(frame)).max())
            assert diff <= 1e-4, (reference.backend, diff)
    assert not np.allclose(exported.predict(frames[0]), exported.predict(frames[1]))  # it reads the frame


@pytest.mark.parametrize("name", POLICIES)
def test_the_controller_export_gives_the_checkpoints_q_values(name: str) -> None:
    """Two episodes (the second after reset), longer than L so the window slides. Against today's path for a
    ``.pt`` (traced into ONNX Runtime in memory): 1e-5 (measured: bit-identical). Against PyTorch eager: 1e-5 of
    the Q-values' scale max(1, |Q|), since the trained Q-values reach ~80, where one float32 step is 7.6e-6 and
    the two libraries' matrix products sum in different orders (measured: 3.4e-7 to 6e-7 of the scale)."""
    exported = ExportedPolicy(read_manifest(EXPORTS_DIR), name)
    network = load_policy(shipped_weights(name), algo=name)
    eager, in_memory = IncrementalPolicy(network, backend="torch"), IncrementalPolicy(network, backend="onnxruntime")
    rng = np.random.default_rng(0)
    for episode_len in (23, 6):
        for policy in (exported, eager, in_memory):
            policy.reset()
        for _ in range(episode_len):
            obs = rng.uniform(0.03, 1.0, (84, 84)).astype(np.float32)
            got, want, traced = exported.step(obs), eager.step(obs), in_memory.step(obs)
            np.testing.assert_allclose(got.q_values, traced.q[0].numpy(), rtol=0, atol=1e-5)
            np.testing.assert_allclose(got.q_values, want.q[0].numpy(), rtol=0, atol=q_tolerance(want.q.numpy()))
            if want.attention is not None:
                assert got.attention is not None
                np.testing.assert_allclose(got.attention, want.attention[0].numpy(), rtol=0, atol=1e-5)
            if want.hidden is not None:
                assert got.hidden is not None
                np.testing.assert_allclose(got.hidden, want.hidden[0].numpy(), rtol=0, atol=1e-5)


def test_a_300_step_flight_takes_the_same_action_on_every_step() -> None:
    """The shipped DARQN flies Env-5 in the simulator from the checkpoint (torch); the export sees the same
    observations and must choose the same action at each of the 300 steps."""
    exported = ExportedPolicy(read_manifest(EXPORTS_DIR), "darqn")
    reference = IncrementalPolicy(load_policy(shipped_weights("darqn"), algo="darqn"), backend="torch")
    env = UavOAEnv("Env-5")
    actions, episodes, margins = [], 1, []
    try:
        obs, _info = env.reset(seed=0)
        while len(actions) < 300:
            want = reference.step(obs).q[0].numpy()
            got = exported.step(obs).q_values
            assert int(np.argmax(got)) == int(np.argmax(want)), (len(actions), got, want)
            margins.append(float(np.sort(want)[-1] - np.sort(want)[-2]))
            actions.append(int(np.argmax(want)))
            obs, _r, terminated, truncated, _i = env.step(actions[-1])
            if terminated or truncated:  # a collision: the flight goes on from a new start, both policies reset
                episodes += 1
                obs, _info = env.reset()
                reference.reset()
                exported.reset()
    finally:
        env.close()
    assert len(set(actions)) > 1, "it flew more than one action"
    print(f"\n300 steps in {episodes} episode(s); smallest margin between the best two Q-values {min(margins):.2e}")
