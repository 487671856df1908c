"""Training the control networks with N actor processes on Ray, a central replay and one learner (Ape-X / R2D2
style): ``uav-oa train control --actors N [--ray ADDRESS]``.

Who does what:

- **Actors** (:class:`RolloutActor`, one Ray actor each, 1 CPU, torch at one intra-op thread): fly the
  training episodes epsilon-greedily with the newest weights they were sent, each with its own constant
  epsilon from the Ape-X ladder (:mod:`models.cluster.actor_ladder`), and report every ``chunk_steps`` env
  steps (and at each episode end) with the frames, actions, rewards and end flags of that chunk.
- **The learner** (this process, the driver): the single-process trainer's :class:`~models.control.learner.Learner`,
  :class:`~models.control.replay.ReplayBuffer`, curriculum, log and checkpoints
  (:func:`models.control.trainer.prepare_run` sets them up the same way). An episode enters the replay whole
  when its last chunk arrives (the ring stores each episode in consecutive slots); the learner then does the
  updates the replay ratio owes (:func:`~models.cluster.actor_ladder.updates_owed`: one per ``train_frequency``
  env steps, 4 by default, as the single-process trainer) and publishes its weights every ``sync_every`` (K)
  updates; an actor takes the newest at the start of its next chunk.
- **Central decisions**: every episode's world and env seed are chosen here at dispatch (the curriculum's
  world; seed :func:`~models.control.trainer.episode_seed` of the run seed and a dispatch counter), and the
  promotion rule runs here on the episodes of all actors in the order they end; an episode that flew a world
  the curriculum has since left is logged but not counted. The stall rule (``stall_steps``) is the run's
  config, sent to every actor, and each episode's stall flag is logged here.

Sequences and hidden state: an actor sends whole episodes in chunks; the replay samples the recurrent nets'
sequences from them as in the single-process trainer. The "stored state" of a sequence is its L - 1 frames
before the first target: the networks start their LSTM from zero at each window's first frame
(:mod:`models.control.networks`), so no LSTM state is stored and none can go stale (R2D2's burn-in problem does
not arise).

Failures: an actor that dies (killed, out of memory, its node gone) is replaced by a new one in its slot (same
epsilon), its unfinished episode dropped, and the run goes on to its budget; a slot that dies twice before
reporting once, or more than ``max_restarts`` replacements, ends the run with one error line. An actor whose
uav-oa version or received weights hash differs from the learner's stops the run with one error line. No
report for ``stall_timeout_s`` is an error too, never a hang.

Checkpoints: those of the single-process trainer (same folders, ``state.pt`` + ``replay.pt``), with an ``actors``
entry in ``state.pt`` (:data:`ACTOR_CHECKPOINT_KEY`: actors, K, chunk steps, replay ratio, ladder, dispatch
counter, restarts). Running the same command again resumes from the newest one; episodes in flight at the
checkpoint are lost, and actors' timing decides the order episodes arrive in, so a resumed (or repeated) actor
run is not bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from models.cluster.actor_ladder import (
    APEX_ALPHA,
    APEX_EPSILON,
    DEFAULT_CHUNK_STEPS,
    DEFAULT_SYNC_EVERY,
    WeightSync,
    counts_for_curriculum,
    epsilon_ladder,
    updates_owed,
)
from models.cluster.errors import ClusterError
from models.cluster.session import RayOptions, import_ray, one_thread_per_task, package_version, ray_session
from models.control.checkpoints import export_policy, load_checkpoint
from models.control.curriculum import episode_world, record_episode
from models.control.incremental import IncrementalPolicy
from models.control.networks import make_network
from models.control.replay import encode_frames
from models.control.train_checkpoint import save_checkpoint
from models.control.train_config import TrainConfig
from models.control.trainer import TrainResult, episode_seed, evaluate, make_env, prepare_run
from models.control.training_log import plot_learning_curves, progress_bar

ACTOR_CHECKPOINT_KEY = "actors"
"""The ``state.pt`` entry an actor run adds to the trainer's checkpoint."""
ACTOR_RUN_FORMAT = "uav-oa/actor-run-1"


@dataclass(frozen=True)
class ActorOptions:
    """``--actors N``, ``--ray``/``--ray-timeout``, ``--sync-every`` and the failure limits."""

    actors: int
    ray: RayOptions = field(default_factory=RayOptions)
    sync_every: int = DEFAULT_SYNC_EVERY
    """K: learner updates between weight publications."""
    chunk_steps: int = DEFAULT_CHUNK_STEPS
    """Env steps an actor flies between reports."""
    epsilon: float = APEX_EPSILON
    alpha: float = APEX_ALPHA
    max_restarts: int = 100
    """Actor replacements allowed in one run before it stops with an error."""
    stall_timeout_s: float = 600.0
    """No actor reporting for this long is an error."""
    learner_version: str | None = None
    """The version actors must have (None: this install's; the tests pass another to see the refusal)."""
    on_chunk: Callable[[dict[str, Any]], None] | None = field(default=None, compare=False)
    """Called after every chunk with ``{slot, pid, env_step, collected}`` (the tests kill an actor from here)."""

    def __post_init__(self) -> None:
        if self.actors < 1:
            raise ClusterError(f"--actors must be >= 1, got {self.actors}")
        if self.chunk_steps < 1:
            raise ClusterError(f"chunk_steps must be >= 1, got {self.chunk_steps}")
        if self.sync_every < 1:
            raise ClusterError(f"--sync-every must be >= 1 update, got {self.sync_every}")
        if not self.stall_timeout_s > 0:
            raise ClusterError(f"stall_timeout_s must be > 0, got {self.stall_timeout_s}")
        epsilon_ladder(self.actors, self.epsilon, self.alpha)


def weights_hash(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 (16 hex digits) of a state dict's names and bytes, in key order."""
    h = hashlib.sha256()
    for name in sorted(state):
        h.update(name.encode())
        h.update(state[name].detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


# ---- the actor -------------------------------------------------------------------------------------------
class RolloutActor:
    """One actor process (made a Ray actor by :func:`train_with_actors`; plain Python for the unit tests)."""

    def __init__(self, config: dict[str, Any], slot: int, epsilon: float, seed: int, chunk_steps: int,
                 learner_version: str) -> None:
        one_thread_per_task()
        self.config = TrainConfig.from_dict(config)
        self.slot, self.epsilon, self.chunk_steps = slot, epsilon, chunk_steps
        self.learner_version = learner_version
        self.version = package_version()
        self.rng = np.random.default_rng(np.random.SeedSequence([self.config.seed, slot, seed]))
        self.network = make_network(self.config.algo, self.config.network_config())
        self.network.eval()
        self.policy = IncrementalPolicy(self.network)
        self.weights_version = 0
        self.envs: dict[str, Any] = {}
        self.env: Any = None
        self.obs: Any = None

    def collect(self, task: dict[str, Any] | None, version: int, sha: str,
                state: dict[str, torch.Tensor] | None) -> dict[str, Any]:
        """Fly up to ``chunk_steps`` env steps: of a new episode when ``task`` (world, seed) is given, else of
        the current one; load ``state`` first when given (checked against ``sha``)."""
        if self.version != self.learner_version:
            raise ClusterError(f"actor {self.slot} (pid {os.getpid()}) runs uav-oa {self.version}, the learner "
                               f"{self.learner_version}: install the same version on every node")
        if state is not None:
            self.network.load_state_dict(state)
            got = weights_hash(self.network.state_dict())
            if got != sha:
                raise ClusterError(f"actor {self.slot} (pid {os.getpid()}) holds weights {got} after loading "
                                   f"version {version}, the learner sent {sha}")
            self.weights_version = version
        first = None
        dtype = self.config.frame_dtype
        if task is not None:
            world = str(task["world"])
            if world not in self.envs:
                self.envs[world] = make_env(world, self.config, stall=True)
            self.env = self.envs[world]
            self.obs, _ = self.env.reset(seed=int(task["seed"]))
            self.policy.reset()
            first = encode_frames(self.obs, dtype)
        if self.env is None:
            raise ClusterError(f"actor {self.slot} was asked to continue an episode it never started")
        frames, actions, rewards, terminated, truncated = [], [], [], [], []
        info: dict[str, Any] = {}
        done = False
        for _ in range(self.chunk_steps):
            q = self.policy.step(self.obs).q
            if self.rng.random() < self.epsilon:
                action = int(self.rng.integers(q.shape[-1]))
            else:
                action = int(q.argmax(dim=-1).item())
            self.obs, reward, term, trunc, info = self.env.step(action)
            frames.append(encode_frames(self.obs, dtype))
            actions.append(action)
            rewards.append(float(reward))
            terminated.append(bool(term))
            truncated.append(bool(trunc))
            if term or trunc:
                done = True
                break
        return {
            "slot": self.slot, "pid": os.getpid(), "weights_version": self.weights_version, "first": first,
            "frames": np.stack(frames), "actions": actions, "rewards": rewards, "terminated": terminated,
            "truncated": truncated, "done": done,
            "info": {"steps": int(info.get("steps", 0)), "collision": bool(info.get("collision", False)),
                     "stall": bool(info.get("stall", False))} if done else None,
        }

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


# ---- the learner's side ----------------------------------------------------------------------------------
def _decode(frame: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """A frame as the actor encoded it, back to the float observation the replay encodes (exactly)."""
    if frame.dtype == np.uint8:
        return frame.astype(np.float32) / np.float32(255.0)
    return frame.astype(np.float32)


@dataclass
class _Episode:
    """An episode being flown by an actor: its world, index and the chunks so far."""

    world: str
    index: int
    first: Any = None
    chunks: list[dict[str, Any]] = field(default_factory=list)

    @property
    def steps(self) -> int:
        return sum(len(c["actions"]) for c in self.chunks)


@dataclass
class _Slot:
    index: int
    epsilon: float
    handle: Any = None
    pid: int | None = None
    incarnation: int = 0
    reported: bool = False
    """The current incarnation has delivered a chunk."""
    deaths_unreported: int = 0
    weights_version: int = 0
    episode: _Episode | None = None


class ActorTrainResult(NamedTuple):
    """What :func:`train_with_actors` returns besides the trainer's result."""

    result: TrainResult
    pids: dict[int, int]
    """Env steps (of finished episodes) per actor process id."""
    restarts: int
    wall_s: float
    env_steps: int
    """Env steps of this call (not counting a resumed run's earlier ones)."""
    updates: int
    """Learner updates of this call."""


class _Run:
    """The driver's loop (module docstring)."""

    def __init__(self, ray: Any, config: TrainConfig, run_dir: Path, options: ActorOptions,
                 init_from: Path | None) -> None:
        self.ray, self.config, self.run_dir, self.options = ray, config, run_dir, options
        start = prepare_run(config, run_dir, init_from)
        self.rng, self.learner, self.replay = start.rng, start.learner, start.replay
        self.progress, self.log, self.learning_from = start.progress, start.log, start.learning_from
        self.final_ckpt = start.found[-1] if start.found else run_dir
        saved = load_checkpoint(start.found[-1]).get(ACTOR_CHECKPOINT_KEY) if start.found else None
        self.dispatched = int(saved["dispatched"]) if saved else self.progress.episode
        self.restarts = 0
        self.start_step, self.start_updates = self.progress.env_step, self.learner.updates
        self.update_base = self.learner.updates - updates_owed(self.progress.env_step, self.learning_from,
                                                               config.train_frequency)
        self.ladder = epsilon_ladder(options.actors, options.epsilon, options.alpha)
        self.slots = [_Slot(i, eps) for i, eps in enumerate(self.ladder)]
        self.version = options.learner_version or package_version()
        self.sync = WeightSync(options.sync_every)
        self.weights: tuple[int, str, Any] = (0, "", None)
        self.inflight: dict[Any, _Slot] = {}
        self.pids: dict[int, int] = {}
        self.collected = 0
        self.eval_envs: dict[str, Any] = {}
        self.remote = ray.remote(num_cpus=1, max_restarts=0)(RolloutActor)
        self.log.write({"kind": "actors", "env_step": self.progress.env_step, "actors": options.actors,
                        "epsilons": self.ladder, "sync_every": options.sync_every,
                        "chunk_steps": options.chunk_steps, "replay_ratio": config.train_frequency,
                        "learner_pid": os.getpid(), "version": self.version})

    # -- actors
    def spawn(self, slot: _Slot) -> None:
        slot.incarnation += 1
        slot.reported = False
        slot.episode = None
        slot.weights_version = 0
        slot.handle = self.remote.remote(self.config.to_dict(), slot.index, slot.epsilon, slot.incarnation,
                                         self.options.chunk_steps, self.version)

    def publish(self) -> None:
        state = {k: v.detach().cpu().clone() for k, v in self.learner.online.state_dict().items()}
        version = self.sync.publish(self.learner.updates)
        self.weights = (version, weights_hash(state), self.ray.put(state))

    def dispatch(self, slot: _Slot) -> None:
        task = None
        if slot.episode is None:
            world = episode_world(self.config, self.progress.curriculum, self.rng)
            slot.episode = _Episode(world, self.dispatched)
            task = {"world": world, "seed": episode_seed(self.config.seed, self.dispatched)}
            self.dispatched += 1
        version, sha, ref = self.weights
        send = ref if slot.weights_version < version else None
        future = slot.handle.collect.remote(task, version, sha, send)
        self.inflight[future] = slot

    def receive(self, future: Any, slot: _Slot) -> dict[str, Any] | None:
        """The chunk, or None when the actor died (then it is replaced)."""
        ray = self.ray
        try:
            return dict(ray.get(future))
        except ray.exceptions.RayTaskError as err:
            cause = getattr(err, "cause", None) or err
            text = str(cause).strip().splitlines()[0] if str(cause).strip() else type(cause).__name__
            if isinstance(cause, ClusterError):
                raise ClusterError(text) from None
            raise ClusterError(f"actor {slot.index} failed: {type(cause).__name__}: {text}") from None
        except ray.exceptions.RayActorError as err:
            slot.deaths_unreported = 0 if slot.reported else slot.deaths_unreported + 1
            self.restarts += 1
            first = (str(err).strip().splitlines() or ["?"])[0]
            if slot.deaths_unreported >= 2:
                raise ClusterError(f"actor {slot.index} died twice before its first report ({first})") from None
            if self.restarts > self.options.max_restarts:
                raise ClusterError(f"{self.restarts} actors died in this run (more than the "
                                   f"{self.options.max_restarts} allowed); the last: {first}") from None
            self.log.write({"kind": "actor_restart", "env_step": self.progress.env_step, "actor": slot.index,
                            "pid": slot.pid, "restarts": self.restarts,
                            "lost_steps": slot.episode.steps if slot.episode else 0})
            print(f"uav-oa: actor {slot.index} (pid {slot.pid}) died; replaced", file=sys.stderr)
            self.spawn(slot)
            return None

    # -- learning
    def finish_episode(self, slot: _Slot, t_start: float) -> None:
        ep = slot.episode
        assert ep is not None and ep.first is not None
        slot.episode = None
        config, progress, replay = self.config, self.progress, self.replay
        replay.start_episode(_decode(ep.first))
        ep_return = 0.0
        for c in ep.chunks:
            for i, action in enumerate(c["actions"]):
                replay.add(action, c["rewards"][i], c["terminated"][i], c["truncated"][i], _decode(c["frames"][i]))
                ep_return += float(c["rewards"][i])
        steps = ep.steps
        before = progress.env_step
        progress.env_step += steps
        self.pids[int(slot.pid or 0)] = self.pids.get(int(slot.pid or 0), 0) + steps
        losses, qs = [], []
        target = self.update_base + updates_owed(progress.env_step, self.learning_from, config.train_frequency)
        while self.learner.updates < target:
            stats = self.learner.update(self.learner.sample(replay, self.rng))
            losses.append(stats.loss)
            qs.append(stats.q_mean)
            if self.sync.due(self.learner.updates):
                self.publish()
        info = ep.chunks[-1]["info"] or {}
        self.log.write({
            "kind": "episode", "env_step": progress.env_step, "episode": progress.episode, "world": ep.world,
            "steps": steps, "return": ep_return, "collision": bool(info.get("collision", False)),
            "epsilon": slot.epsilon, "stall": bool(info.get("stall", False)), "updates": self.learner.updates,
            "loss": float(torch.stack(losses).mean()) if losses else None,
            "q_mean": float(torch.stack(qs).mean()) if qs else None,
            "wall_s": round(time.perf_counter() - t_start, 3), "actor": slot.index, "pid": slot.pid,
            "weights_version": ep.chunks[-1]["weights_version"], "dispatch": ep.index,
        })
        progress.episode += 1
        cur = progress.curriculum
        if counts_for_curriculum(ep.world, cur.stage, config.curriculum):
            promoted = record_episode(config, cur, steps, progress.env_step)
            if promoted is not None:
                self.log.write({"kind": "promote", "env_step": progress.env_step, "from": ep.world,
                                "to": promoted[1], "reason": promoted[0]})
        if config.eval_every and progress.env_step // config.eval_every > before // config.eval_every:
            res = evaluate(self.learner.online, config, self.eval_envs)
            mean_steps = float(np.mean([r.mean for r in res.values()]))
            self.log.write({"kind": "eval", "env_step": progress.env_step,
                            "worlds": {w: r.as_dict() for w, r in res.items()}, "mean_steps": mean_steps})
        if progress.env_step >= progress.next_checkpoint or progress.env_step >= config.total_env_steps:
            while progress.next_checkpoint <= progress.env_step:
                progress.next_checkpoint += config.checkpoint_every
            self.checkpoint()

    def checkpoint(self) -> None:
        o = self.options
        extra = {ACTOR_CHECKPOINT_KEY: {
            "format": ACTOR_RUN_FORMAT, "actors": o.actors, "sync_every": o.sync_every, "chunk_steps": o.chunk_steps,
            "replay_ratio": self.config.train_frequency, "epsilons": self.ladder, "dispatched": self.dispatched,
            "restarts": self.restarts}}
        self.final_ckpt = save_checkpoint(self.run_dir, self.config, self.learner, self.replay, self.progress,
                                          self.rng, extra)
        self.log.write({"kind": "checkpoint", "env_step": self.progress.env_step, "path": self.final_ckpt.name,
                        "updates": self.learner.updates})

    # -- the loop
    def run(self) -> ActorTrainResult:
        config, progress, ray = self.config, self.progress, self.ray
        t_start = time.perf_counter()
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < self.options.actors:
            raise ClusterError(f"--actors {self.options.actors} needs {self.options.actors} CPUs (one per actor); "
                               f"the Ray cluster has {cpus}")
        self.publish()
        try:
            for slot in self.slots:
                self.spawn(slot)
            with progress_bar(config.total_env_steps, progress.env_step, f"{config.algo} x{len(self.slots)}",
                              config.progress) as bar:
                if progress.env_step < config.total_env_steps:
                    for slot in self.slots:
                        self.dispatch(slot)
                while progress.env_step < config.total_env_steps:
                    ready, _ = ray.wait(list(self.inflight), num_returns=1, timeout=self.options.stall_timeout_s)
                    if not ready:
                        raise ClusterError(f"no actor reported for {self.options.stall_timeout_s:g} s")
                    slot = self.inflight.pop(ready[0])
                    chunk = self.receive(ready[0], slot)
                    if chunk is not None:
                        self.take(slot, chunk, bar, t_start)
                    if progress.env_step < config.total_env_steps:
                        self.dispatch(slot)
        finally:
            for slot in self.slots:
                if slot.handle is not None:
                    ray.kill(slot.handle)
            for env in self.eval_envs.values():
                env.close()
        policy_path = self.run_dir / "policy.pt"
        export_policy(self.learner.online, policy_path, extra={"env_steps": progress.env_step, "seed": config.seed})
        plot_learning_curves([self.run_dir], self.run_dir / "learning_curve.png")
        result = TrainResult(self.run_dir, progress.env_step, self.learner.updates, progress.episode,
                             self.final_ckpt, policy_path)
        return ActorTrainResult(result, dict(self.pids), self.restarts, time.perf_counter() - t_start,
                                progress.env_step - self.start_step, self.learner.updates - self.start_updates)

    def take(self, slot: _Slot, chunk: dict[str, Any], bar: Any, t_start: float) -> None:
        slot.pid, slot.reported, slot.deaths_unreported = int(chunk["pid"]), True, 0
        slot.weights_version = int(chunk["weights_version"])
        ep = slot.episode
        assert ep is not None
        if chunk["first"] is not None:
            ep.first = chunk["first"]
        ep.chunks.append(chunk)
        n = len(chunk["actions"])
        self.collected += n
        bar.update(n)
        if chunk["done"]:
            self.finish_episode(slot, t_start)
        bar.set_postfix(updates=self.learner.updates, restarts=self.restarts, refresh=False)
        if self.options.on_chunk is not None:
            self.options.on_chunk({"slot": slot.index, "pid": slot.pid, "env_step": self.progress.env_step,
                                   "collected": self.collected})


def train_with_actors(config: TrainConfig, run_dir: Path, options: ActorOptions,
                      init_from: Path | None = None) -> ActorTrainResult:
    """Train (or resume) with ``options.actors`` actors until ``total_env_steps``; see the module. Uses the Ray
    this process is already connected to, else joins or starts one per ``options.ray``."""
    ray = import_ray()
    threads = torch.get_num_threads()
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    try:
        if ray.is_initialized():
            return _Run(ray, config, Path(run_dir), options, init_from).run()
        with ray_session(options.ray) as info:
            print(f"uav-oa: training with {options.actors} actors on Ray {info.address} ({info.cpus} CPUs, "
                  f"Ray {info.ray_version})", file=sys.stderr)
            return _Run(ray, config, Path(run_dir), options, init_from).run()
    finally:
        torch.set_num_threads(threads)


def main(config: TrainConfig, run_dir: Path, options: ActorOptions, init_from: Path | None = None) -> int:
    """Entry point for the CLI: train, print the one-line summary (the trainer's, with the actors'), return 0."""
    res = train_with_actors(config, run_dir, options, init_from)
    r = res.result
    rate = res.env_steps / res.wall_s if res.wall_s > 0 else 0.0
    print(json.dumps({"run_dir": str(r.run_dir), "env_steps": r.env_steps, "updates": r.updates,
                      "episodes": r.episodes, "checkpoint": str(r.final_checkpoint), "policy": str(r.policy_path),
                      "actors": options.actors, "actor_pids": sorted(res.pids), "restarts": res.restarts,
                      "env_steps_per_s": round(rate, 2)}))
    return 0


__all__ = ["ACTOR_CHECKPOINT_KEY", "ActorOptions", "ActorTrainResult", "RolloutActor", "main", "train_with_actors",
           "weights_hash"]
