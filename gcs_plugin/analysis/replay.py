"""Replay a bag's camera frames through a depth function and a controller offline, and compare actions.

At each recorded decision the frame the decision was made on (ours: the camera frame whose
``header.stamp`` equals the command's; other bags: the newest frame at the decision's log time) goes
through the depth source, :func:`flight.observation.depth_to_observation`, and a
:class:`flight.observation.History` (L = 10, advanced once per decision, as in flight), and the controller
picks an action. Only decision frames are decoded, so a replay runs as fast as the CPU allows.

Decisions: our action topic (with the frame stamp of the matching command), else the commands (their
action inferred from the yaw rate), else one every ``decision_period_s`` of camera time (nothing to
compare with then). The agreement is the fraction of decisions where the replayed action equals the
recorded one.

Pluggable parts:

* :data:`DepthFn` ``(rgb uint8 (H, W, 3)) -> depth metres (H, W)``; :func:`load_depth_fn` builds the depth
  network (``models.depth.estimator.DepthEstimator``) lazily; ``recorded`` uses the bag's own depth topic;
* :class:`Controller` (``reset()``, ``act(history) -> Action``; :class:`flight.policy.Policy` baselines
  fit); :func:`load_controller` builds the baselines or a control network from a checkpoint
  (``models.control``) lazily, so nothing imports torch unless a network is asked for.
"""

from __future__ import annotations

import bisect
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from bags.images import decode_image, stamp_ns
from bags.reader import Bag
from flight.actions import Action
from flight.commands import CommandConfig
from flight.observation import HISTORY_LENGTH, History, ObservationConfig, depth_to_observation
from flight.policy import make_baseline
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.names import BASELINES, NETWORKS, POLICIES
from gcs_plugin.analysis.series import F32, U8, FlightData, decode_depth, iter_frames

DepthFn = Callable[[U8], F32]
"""A depth source: RGB uint8 (H, W, 3) -> metric depth float32 (H, W) (inf = no return)."""
FrameDepthFn = Callable[[int, U8], F32]
"""A depth source that may also look at the frame's stamp (ns): how recorded depth is looked up."""



class Controller(Protocol):
    """A controller over the observation history (``reset`` starts a flight)."""

    def reset(self) -> None: ...

    def act(self, observation: History) -> Action: ...


@dataclass(frozen=True)
class Decision:
    """One recorded decision."""

    t_ns: int
    """Log time of the decision (when its action/command was recorded)."""
    frame_stamp_ns: int
    """Receive time of the frame it was made on (0: unknown, use the newest frame at ``t_ns``)."""
    recorded: Action | None


@dataclass
class ReplayResult:
    """What the replay did and how it compares."""

    controller: str
    depth_source: str
    decisions: int = 0
    compared: int = 0
    agree: int = 0
    skipped_decisions: int = 0
    """Decisions before the first camera frame (not replayed)."""
    times_s: list[float] = field(default_factory=list)
    recorded: list[int | None] = field(default_factory=list)
    replayed: list[int] = field(default_factory=list)
    confusion: list[list[int]] = field(default_factory=lambda: [[0] * len(Action) for _ in Action])
    """``confusion[recorded][replayed]`` counts."""
    wall_s: float = 0.0

    @property
    def agreement(self) -> float | None:
        """Fraction of compared decisions with the same action, or None if nothing was compared."""
        return self.agree / self.compared if self.compared else None

    def differences(self) -> list[tuple[float, int, int]]:
        """``(t_s, recorded, replayed)`` where they differ."""
        return [
            (t, r, p) for t, r, p in zip(self.times_s, self.recorded, self.replayed, strict=True)
            if r is not None and r != p
        ]

    def to_dict(self, max_differences: int = 50) -> dict[str, Any]:
        """JSON-ready summary (the first ``max_differences`` differences)."""
        diffs = self.differences()
        return {
            "controller": self.controller,
            "depth_source": self.depth_source,
            "decisions": self.decisions,
            "compared": self.compared,
            "agreement_pct": None if self.agreement is None else 100.0 * self.agreement,
            "skipped_decisions": self.skipped_decisions,
            "confusion": self.confusion,
            "differences": [
                {"t_s": round(t, 4), "recorded": Action(r).name, "replayed": Action(p).name}
                for t, r, p in diffs[:max_differences]
            ],
            "differences_total": len(diffs),
            "wall_s": self.wall_s,
            "decisions_per_s": self.decisions / self.wall_s if self.wall_s > 0 else None,
        }


# ---- decisions -------------------------------------------------------------------------------------
def decision_points(data: FlightData, decision_period_s: float | None = None) -> list[Decision]:
    """The bag's decisions (see the module docstring)."""
    period = decision_period_s or CommandConfig().decision_period_s
    stamped = data.command_t.size and bool(np.any(data.command_stamp > 0))
    if data.action_source == "topic" and data.action_t.size:
        cmd_t = data.command_t
        out = []
        for t, a in zip(data.action_t, data.actions, strict=True):
            stamp = 0
            if stamped:
                i = int(np.argmin(np.abs(cmd_t - t)))
                if abs(int(cmd_t[i]) - int(t)) <= int(0.5 * period * 1e9) and data.command_stamp[i] > 0:
                    stamp = int(data.command_stamp[i])
            out.append(Decision(int(t), stamp, Action(int(a))))
        return out
    if data.action_source == "command":
        return [
            Decision(int(t), int(s) if s > 0 else 0, Action(int(a)))
            for t, s, a in zip(data.command_t, data.command_stamp, data.actions, strict=True)
        ]
    if data.camera_t.size == 0:
        return []
    step = int(period * 1e9)
    times = np.arange(int(data.camera_t[0]), int(data.camera_t[-1]) + 1, step)
    return [Decision(int(t), 0, None) for t in times]


def frame_indices(data: FlightData, decisions: Iterable[Decision]) -> list[int]:
    """Index (into the camera topic, in log-time order) of each decision's frame; -1 where none."""
    log_t = data.camera_t.tolist()
    stamps = data.camera_stamp.tolist()
    stamp_index: dict[int, int] = {}
    for i, s in enumerate(stamps):
        if s > 0:
            stamp_index.setdefault(int(s), i)
    sorted_stamps = sorted((s, i) for i, s in enumerate(stamps) if s > 0)
    keys = [s for s, _ in sorted_stamps]
    out = []
    for d in decisions:
        if d.frame_stamp_ns > 0 and d.frame_stamp_ns in stamp_index:
            out.append(stamp_index[d.frame_stamp_ns])
        elif d.frame_stamp_ns > 0 and keys:
            j = bisect.bisect_right(keys, d.frame_stamp_ns) - 1
            out.append(sorted_stamps[j][1] if j >= 0 else -1)
        else:
            out.append(bisect.bisect_right(log_t, d.t_ns) - 1)
    return out


# ---- the replay ------------------------------------------------------------------------------------
def replay(
    bag: Bag,
    data: FlightData,
    depth: DepthFn | FrameDepthFn,
    controller: Controller,
    *,
    controller_name: str = "controller",
    depth_name: str = "depth function",
    frame_depth: bool = False,
    observation: ObservationConfig | None = None,
    history_length: int = HISTORY_LENGTH,
    progress: bool = True,
) -> ReplayResult:
    """Run the decisions of an open bag through ``depth`` and ``controller`` (see the module docstring).

    ``frame_depth=True`` means ``depth`` is a :data:`FrameDepthFn` (called with the frame's stamp too).
    """
    if "camera" not in data.kinds:
        raise AnalysisError(f"{data.name}: --replay needs a camera topic, and the bag has none")
    obs_cfg = observation or ObservationConfig()
    decisions = decision_points(data)
    indices = frame_indices(data, decisions)
    result = ReplayResult(controller=controller_name, depth_source=depth_name, decisions=len(decisions))
    history = History(history_length, (obs_cfg.size, obs_cfg.size))
    controller.reset()
    order = sorted(range(len(decisions)), key=lambda k: (indices[k], decisions[k].t_ns))
    pending = [k for k in order if indices[k] >= 0]
    result.skipped_decisions = len(decisions) - len(pending)
    bar = _progress(len(pending), progress)
    started = time.perf_counter()
    pos = 0
    chosen: dict[int, int] = {}
    for index, (_, frame_stamp, msg) in enumerate(iter_frames(bag, data.kinds["camera"])):
        if pos >= len(pending):
            break
        if indices[pending[pos]] != index:
            continue
        rgb = decode_image(msg)
        dep = depth(frame_stamp, rgb) if frame_depth else depth(rgb)  # type: ignore[call-arg,arg-type]
        obs = depth_to_observation(dep, obs_cfg)
        while pos < len(pending) and indices[pending[pos]] == index:
            history.push(obs)
            chosen[pending[pos]] = int(controller.act(history))
            pos += 1
            bar.update(1)
    bar.close()
    result.wall_s = time.perf_counter() - started
    start = data.start_ns or 0
    for k, d in enumerate(decisions):
        if k not in chosen:
            continue
        act = chosen[k]
        rec = None if d.recorded is None else int(d.recorded)
        result.times_s.append((d.t_ns - start) * 1e-9)
        result.recorded.append(rec)
        result.replayed.append(act)
        if rec is not None:
            result.compared += 1
            result.agree += int(rec == act)
            result.confusion[rec][act] += 1
    return result


def _progress(total: int, enabled: bool) -> Any:
    return tqdm(total=total, desc="replay", unit="decision", disable=not enabled, file=sys.stderr, leave=False)


# ---- depth sources ---------------------------------------------------------------------------------
def recorded_depth(bag: Bag, data: FlightData) -> FrameDepthFn:
    """The bag's own depth topic as a depth source: the depth frame with the camera frame's stamp (ours),
    else the newest depth frame at that stamp."""
    topic = data.kinds.get("depth")
    if topic is None:
        raise AnalysisError(f"{data.name}: --depth recorded needs a depth topic, and the bag has none")
    frames: list[tuple[int, Any]] = [(stamp_ns(msg) or ts, msg) for ts, msg in bag.messages(topic)]
    frames.sort(key=lambda f: f[0])
    keys = [s for s, _ in frames]
    cache: dict[int, F32] = {}

    def depth(stamp: int, rgb: U8) -> F32:
        j = bisect.bisect_right(keys, stamp) - 1
        if j < 0:
            j = 0
        if j not in cache:
            cache.clear()
            cache[j] = decode_depth(frames[j][1])
        return cache[j]

    return depth


def load_depth_fn(checkpoint: Path | None = None) -> DepthFn:
    """The depth network of ``models.depth.estimator`` as a :data:`DepthFn`, imported only now.

    ``DepthEstimator`` is built with ``DepthEstimator.load(checkpoint)`` (``None``: its shipped weights;
    else ``from_checkpoint`` or the constructor) and called through ``predict_image(rgb)`` (any frame size:
    other stacks' cameras too), else ``predict(rgb)`` or ``__call__``.
    """
    # deferred: the depth network loads torch, 1.7 s that `analyze --depth recorded` never needs (measured 2026-12-20)
    try:
        from models.depth.estimator import DepthEstimator
    except ImportError as err:
        raise AnalysisError(
            f"the depth network is not available ({err}); use --depth recorded for bags with a depth topic"
        ) from err
    cls: Any = DepthEstimator
    try:
        factory = getattr(cls, "load", None) or getattr(cls, "from_checkpoint", None)
        if factory is not None:
            estimator = factory(checkpoint) if checkpoint is not None else factory()
        else:
            estimator = cls(checkpoint) if checkpoint is not None else cls()
    except Exception as err:  # any loading failure of a checkpoint is a user error here
        raise AnalysisError(f"cannot load the depth network from {checkpoint or 'its default weights'}: {err}") from err
    predict = getattr(estimator, "predict_image", None) or getattr(estimator, "predict", None) or estimator

    def depth(rgb: U8) -> F32:
        return np.asarray(predict(rgb), dtype=np.float32)

    return depth


# ---- controllers -----------------------------------------------------------------------------------
class NetworkController:
    """A ``models.control`` Q-network over the whole History window (frames + mask), greedy."""

    def __init__(self, network: Any) -> None:
        self.network = network

    def reset(self) -> None:
        return None

    def act(self, observation: History) -> Action:
        import torch  # deferred: torch costs 1.2 s of `uav-oa analyze --replay` with a baseline (measured 2026-12-20)

        frames = torch.from_numpy(observation.frames[None])  # (1, L, H, W)
        mask = torch.from_numpy(observation.mask[None])  # (1, L)
        with torch.inference_mode():
            q = self.network(frames, mask).q
        return Action(int(q.argmax(dim=-1).item()))


def load_controller(name: str, checkpoint: Path | None = None, seed: int = 0) -> Controller:
    """A controller by name: ``straight``/``random`` baselines, or ``dqn``/``d3qn``/``drqn``/``darqn``
    from ``checkpoint`` (:func:`models.control.checkpoints.load_policy`, imported only here: ``analyze`` without
    ``--policy`` needs no torch)."""
    if name in BASELINES:
        if checkpoint is not None:
            raise AnalysisError(f"--policy {name} is a baseline and takes no --checkpoint")
        baseline: Controller = make_baseline(name, seed)
        return baseline
    if name not in NETWORKS:
        raise AnalysisError(f"--policy {name!r}: unknown policy; choose one of {', '.join(POLICIES)}")
    if checkpoint is None:
        raise AnalysisError(f"--policy {name} needs --checkpoint PATH (a policy file or checkpoint of that network)")
    if not checkpoint.exists():
        raise AnalysisError(f"--checkpoint {checkpoint}: no such file or folder")
    # deferred: models.control loads torch, 1.2 s of `uav-oa analyze --replay --policy straight` (measured 2026-12-20)
    from models.control.checkpoints import load_policy
    from models.control.errors import CheckpointError

    try:
        network = load_policy(checkpoint, algo=name)
    except CheckpointError as err:  # its message names the file
        raise AnalysisError(f"cannot load a {name} network: {err}") from err
    except Exception as err:  # torch's own: a bad checkpoint is a user error
        raise AnalysisError(f"cannot load a {name} network from {checkpoint}: {err}") from err
    network.eval()
    return NetworkController(network)
