"""``uav-oa train depth``: pix2pix training of the depth generator, on a CPU budget, resumable.

One step (pix2pix): D on a real pair ``(x, y)`` and a generated pair ``(x, G(x))`` (detached),
``0.5 * (BCE(real, 1) + BCE(fake, 0))``; then G on ``BCE(D(x, G(x)), 1) + 100 * |y - G(x)|_1``.
Adam 2e-4, betas (0.5, 0.999) for both, constant rate; batches of 8 (the paper used 4 on a GPU).
On a split with ``valid`` masks (the randomised export) the L1 counts only the pixels the pair's camera
saw (:func:`batch_valid`).
The data order of epoch ``e`` is ``randperm(N)`` from a generator seeded ``(seed, e)``, so a step's
batch depends only on the step number.

Run folder (``runs/depth/`` by default, or ``runs/depth-ft/`` for fine-tuning):

* ``last.pt``: the newest checkpoint (see :mod:`models.depth.checkpoint`, ``kind = "train"``),
  written atomically every ``checkpoint_every_s`` and at the end; ``best.pt``: the one with the best
  validation delta1 so far;
* ``log.jsonl``: one JSON object per line -- ``{"event": "train", "step", "elapsed_s", "g_l1",
  "g_gan", "d_loss", "samples_per_s"}`` every ``log_every`` steps (running means since the last
  line; ``g_l1`` in the generator's normalised (-1, 1) space) and ``{"event": "eval", "step", ...}``
  with the validation metrics of :func:`models.depth.scoring.evaluate_generator` at each checkpoint;
* ``samples/step-NNNNNNN.png`` and ``samples/latest.png``: validation views, RGB | predicted | true.

Budget: ``budget_s`` is the total training time of the run across all its sessions (stored in the
checkpoint); a run started again with the same folder resumes exactly where ``last.pt`` stopped
(weights, both optimisers, step, torch RNG) and stops when the total reaches the budget (or
``max_steps``). The budget, ``max_steps``, ``checkpoint_every_s`` and ``threads`` of the new call
apply; every other setting comes from the checkpoint. SIGTERM or Ctrl-C saves ``last.pt`` first.

Learning rate: constant (pix2pix's first half), or with ``lr_decay_start`` linear to 0 over the
rest of the budget (pix2pix's second half, by training time; :func:`learning_rate`).

Continued training (``init_from``): a new run whose generator (and discriminator when the file has
one) starts from a checkpoint's weights, every layer trainable, with fresh optimisers. It is how a
longer run goes on from a shipped ``depth_g.pt`` when the original run folder is gone.

Fine-tuning (``finetune_from``): the generator (and the discriminator when the file has one) starts
from a Depth-trained checkpoint, the encoder (every down-sampling layer, BatchNorm statistics
included) is frozen -- ``requires_grad = False`` and kept in eval mode -- and the decoder and the
discriminator are retrained on the ``Shift-*`` split, as the paper does with real images
(``freeze = "none"`` trains every layer). The encoder is the U-Net's contracting path, ``gen.down``
(:attr:`~models.depth.networks.UNetGenerator.encoder`); the decoder still reads its features through the
skip connections, so freezing it keeps the features and retrains how they become depth.

Real pairs (``real``): the training part of ``real_split`` over real RGB-D sources
(:mod:`models.depth.real.training_pairs`, :mod:`models.depth.real.split`) replaces ``data_dir``'s splits;
the checkpoints score the training part itself (as the pairs are, not mirrored), so the held-out part is
first seen by ``depth evaluate --real ... --part test``. On splits with masks (real or randomised) the
discriminator's real pair shows the generator's own depth where the truth is unknown, so a hole in the
sensor's depth is not taught as "far".
"""

from __future__ import annotations

import json
import logging
import math
import signal
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any, NamedTuple

import cv2
import numpy as np
import torch
from tqdm import tqdm

from models.depth.batches import mix_takes, mixed_indices
from models.depth.checkpoint import (
    FORMAT,
    VERSION,
    config_from_dict,
    config_to_dict,
    generator_checkpoint,
    generator_from_checkpoint,
    load_checkpoint,
    save_atomic,
)
from models.depth.dataset import TEST_WORLDS, DepthSplit, depth_mm_to_m, load_split, read_manifest, spread_indices
from models.depth.errors import DepthCheckpointError, DepthDatasetError
from models.depth.losses import discriminator_loss, generator_loss, near_pixel_weights
from models.depth.networks import (
    DiscriminatorConfig,
    GeneratorConfig,
    PatchDiscriminator,
    UNetGenerator,
    normalize_depth,
    normalize_rgb,
)
from models.depth.randomize import EffectRanges
from models.depth.real.augment import RealAugmentConfig
from models.depth.real.training_pairs import real_parts
from models.depth.scoring import evaluate_generator, sample_grid
from models.depth.training_log import training_losses

log = logging.getLogger(__name__)


FREEZE_CHOICES = ("encoder", "none")


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    data_dir: str = "runs/depth-data"
    """Root of the exported dataset (``uav-oa dataset depth``)."""
    train_split: str = "train"
    """Split trained on (``shift_train`` for fine-tuning)."""
    val_split: str = "val"
    """Split the checkpoints are scored on (``shift_test`` for fine-tuning)."""
    run_dir: str = "runs/depth"
    """Checkpoints, log and sample grids."""
    batch_size: int = 8
    lr: float = 2e-4
    beta1: float = 0.5
    beta2: float = 0.999
    lambda_l1: float = 100.0
    budget_s: float = 3600.0
    """Total training time of the run (s, wall clock, all sessions together)."""
    max_steps: int | None = None
    """Stop at this step as well (None: only the budget)."""
    checkpoint_every_s: float = 300.0
    """Seconds between checkpoints (each also scores the validation split and draws a grid)."""
    log_every: int = 25
    """Steps between two ``train`` lines of ``log.jsonl``."""
    val_limit: int = 300
    """Validation pairs scored at each checkpoint, evenly spaced over the split (so every world is in)."""
    train_limit: int | None = None
    """Use only the first pairs of the training split (tests, quick runs)."""
    threads: int = 1
    """torch intra-op threads (1 leaves the other core to the rest of the machine)."""
    seed: int = 0
    finetune_from: str | None = None
    """A Depth-trained checkpoint to fine-tune with the encoder frozen (None: train from scratch)."""
    init_from: str | None = None
    """A checkpoint (a training run's or a shipped generator) whose weights a new run starts from, every
    layer trainable, with fresh optimisers (None: random initialisation)."""
    lr_decay_start: float | None = None
    """Fraction of the budget after which the rate falls linearly to 0 at its end (pix2pix's ``linear``
    policy, by training time instead of epochs since the run is timed; None: constant rate)."""
    near_weight: float = 0.0
    """Extra L1 weight on pixels whose true depth is below ``near_depth_m`` (0: pix2pix's plain L1;
    :mod:`models.depth.losses`)."""
    near_depth_m: float = 1.5
    """Depth (m) below which a pixel counts as near for ``near_weight``."""
    real: tuple[str, ...] = ()
    """Real RGB-D sources (``[KIND:]PATH[,KEY=VALUE]...``, paths relative to the working folder) whose
    training part replaces ``data_dir``'s splits (empty: the simulated splits)."""
    real_split: str = "time:0.5"
    """Which pairs of ``real`` train (``time:F``, ``order:F`` or ``recording``); the rest are held out."""
    freeze: str = "encoder"
    """What fine-tuning freezes: ``encoder`` (the down-sampling path) or ``none`` (every layer trains)."""
    mix_sim: float = 0.0
    """With ``real``: the share of each batch drawn from ``data_dir / train_split`` (simulated pairs), so the
    decoder keeps the simulated worlds while it learns the real ones (0: real pairs only)."""
    mix_limit: int = 4000
    """With ``mix_sim``: simulated pairs kept in memory, spread evenly over the split (every world in it)."""
    real_augment: int = 0
    """With ``real``: augmented copies of each real training pair, drawn once from ``seed`` (seen nearer or
    farther by the canonical-camera transform, moved in the frame, in other light:
    :mod:`models.depth.real.augment`), beside the pair and its mirror image (0: none)."""
    real_augment_zoom: tuple[float, float] = RealAugmentConfig.zoom
    """With ``real_augment``: the range of the copies' zoom ``s`` (shown ``s`` times larger at ``1 / s`` times
    the depth), log-uniform."""
    real_augment_camera: bool = False
    """With ``real_augment``: each copy also through another camera's effects (noise, blur, exposure, white
    balance, vignetting, JPEG) from the simulated randomiser's ranges."""
    real_augment_crop: float = 1.0
    """With ``real_augment``: each copy keeps a window of at least this fraction of the width and height, at its
    true place in the view (1: the whole image)."""

    def __post_init__(self) -> None:
        if self.batch_size < 1 or self.log_every < 1 or self.threads < 1:
            raise ValueError("TrainConfig: batch_size, log_every and threads must be >= 1")
        if self.budget_s <= 0 or self.checkpoint_every_s <= 0:
            raise ValueError("TrainConfig: budget_s and checkpoint_every_s must be > 0")
        if self.lr_decay_start is not None and not 0.0 <= self.lr_decay_start < 1.0:
            raise ValueError(f"TrainConfig.lr_decay_start must be in [0, 1), got {self.lr_decay_start}")
        if self.near_weight < 0 or self.near_depth_m <= 0:
            raise ValueError(f"TrainConfig: near_weight must be >= 0 and near_depth_m > 0, got {self.near_weight}, "
                             f"{self.near_depth_m}")
        if self.finetune_from and self.init_from:
            raise ValueError("TrainConfig: give finetune_from or init_from, not both")
        if self.freeze not in FREEZE_CHOICES:
            raise ValueError(f"TrainConfig.freeze must be one of {FREEZE_CHOICES}, got {self.freeze!r}")
        if self.real and not self.finetune_from:
            raise ValueError("TrainConfig: real pairs fine-tune a trained generator: give finetune_from")
        if not 0.0 <= self.mix_sim < 1.0 or self.mix_limit < 1:
            raise ValueError(f"TrainConfig: mix_sim must be in [0, 1) and mix_limit >= 1, got {self.mix_sim}, "
                             f"{self.mix_limit}")
        if self.mix_sim and not self.real:
            raise ValueError("TrainConfig: mix_sim mixes simulated pairs into real ones: give real sources")
        if self.real_augment < 0 or (self.real_augment and not self.real):
            raise ValueError(f"TrainConfig: real_augment copies real pairs: >= 0, and only with real sources, got "
                             f"{self.real_augment}")
        if not self.real_augment and (self.real_augment_camera or self.real_augment_zoom != RealAugmentConfig.zoom
                                      or self.real_augment_crop != RealAugmentConfig.crop):
            raise ValueError("TrainConfig: real_augment_zoom, real_augment_camera and real_augment_crop shape the "
                             "real_augment copies: give real_augment > 0")
        self.augment_config()  # the zoom range is checked where it is used

    def augment_config(self) -> RealAugmentConfig:
        """The real-pair augmentation these fields ask for."""
        return RealAugmentConfig(zoom=self.real_augment_zoom,
                                 camera=EffectRanges() if self.real_augment_camera else None,
                                 crop=self.real_augment_crop)


def learning_rate(base_lr: float, elapsed_s: float, budget_s: float, decay_start: float | None) -> float:
    """The rate at ``elapsed_s`` of a ``budget_s`` run: ``base_lr``, then linear to 0 from ``decay_start``."""
    if decay_start is None:
        return base_lr
    frac = min(1.0, max(0.0, elapsed_s / budget_s))
    if frac <= decay_start:
        return base_lr
    return base_lr * (1.0 - frac) / (1.0 - decay_start)


class TrainResult(NamedTuple):
    """Where a call to :func:`train` left the run."""

    run_dir: Path
    step: int
    elapsed_s: float
    last: Path
    best: Path | None
    val: dict[str, Any]
    """The latest validation metrics."""


_RUN_LENGTH_FIELDS = ("budget_s", "max_steps", "checkpoint_every_s", "threads")


def freeze_encoder(gen: UNetGenerator) -> list[torch.nn.Parameter]:
    """Freeze the encoder (``requires_grad = False``, eval mode); returns the trainable parameters."""
    for p in gen.encoder.parameters():
        p.requires_grad_(False)
    gen.encoder.eval()
    return [p for p in gen.parameters() if p.requires_grad]


def _set_train_mode(gen: UNetGenerator, disc: PatchDiscriminator, frozen: bool) -> None:
    gen.train()
    disc.train()
    if frozen:
        gen.encoder.eval()  # frozen BatchNorm statistics


def batch_tensors(split: DepthSplit, idx: np.ndarray, gcfg: GeneratorConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairs ``idx`` of a split -> RGB (B, 3, S, S) and depth (B, 1, S, S), both normalised."""
    rgb = torch.from_numpy(np.ascontiguousarray(split.rgb[idx])).permute(0, 3, 1, 2)  # (B, 3, S, S)
    depth = torch.from_numpy(depth_mm_to_m(split.depth_mm[idx]))[:, None]  # (B, 1, S, S) metres
    return normalize_rgb(rgb), normalize_depth(depth, gcfg)


def batch_valid(split: DepthSplit, idx: np.ndarray) -> torch.Tensor | None:
    """(B, 1, S, S) float mask of the pixels a randomised pair's camera saw (None: a split without masks).

    Why: around an image narrower than the network's camera the input is filled and the depth is not
    known; the L1 there would teach the network to read the fill as far.
    """
    if split.valid is None:
        return None
    return torch.from_numpy(np.ascontiguousarray(split.valid[idx])).float()[:, None]


def real_pair_depth(y: torch.Tensor, fake: torch.Tensor, seen: torch.Tensor | None) -> torch.Tensor:
    """The depth of the discriminator's real pair: the truth where it is known, the generator's own depth
    elsewhere. Why: masked depth reads as the far limit, and a discriminator shown "far" in every hole of a
    sensor's depth (black screens, glass) or around a narrow image would teach the generator to draw it."""
    return y if seen is None else torch.where(seen > 0, y, fake)


class _Stop:
    """SIGTERM sets ``requested``; the loop saves and returns."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> _Stop:
        try:
            self._old = signal.signal(signal.SIGTERM, self._handle)
        except ValueError:  # not the main thread
            self._old = None
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)


def _log(path: Path, record: dict[str, Any]) -> None:
    with path.open("a") as fh:
        fh.write(json.dumps(record) + "\n")


def _check_train_worlds(split: DepthSplit, name: str) -> None:
    leaked = sorted(set(split.manifest.get("worlds", [])) & set(TEST_WORLDS))
    if leaked:
        raise DepthDatasetError(f"training split {name!r} contains test worlds {leaked}; Env-1..6 are evaluation only")


def _concat(a: DepthSplit, b: DepthSplit) -> DepthSplit:
    """``b``'s pairs after ``a``'s (worlds renumbered after ``a``'s; a split without masks is all seen)."""
    def valid(s: DepthSplit) -> np.ndarray:
        return s.valid if s.valid is not None else np.ones(s.depth_mm.shape, bool)
    worlds = [*a.manifest.get("worlds", []), *b.manifest.get("worlds", [])]
    return DepthSplit(np.concatenate([a.rgb, b.rgb]), np.concatenate([a.depth_mm, b.depth_mm]),
                      np.concatenate([a.world, b.world + len(a.manifest.get("worlds", []))]).astype(np.int16),
                      {**a.manifest, "worlds": worlds, "count": len(a.rgb) + len(b.rgb)}, None,
                      np.concatenate([valid(a), valid(b)]))


def _training_data(cfg: TrainConfig, gcfg: GeneratorConfig) -> tuple[DepthSplit, tuple[int, ...], DepthSplit, str]:
    """The training split, the sizes of its parts (real, then simulated with ``mix_sim``), the split the
    checkpoints score, and that one's name in the log."""
    if not cfg.real:
        data = Path(cfg.data_dir)
        train_set = load_split(data / cfg.train_split, limit=cfg.train_limit)
        _check_train_worlds(train_set, cfg.train_split)
        val = load_split(data / cfg.val_split, limit=cfg.val_limit, spread=True)
        return train_set, (len(train_set.rgb),), val, cfg.val_split
    train_set, fit = real_parts(cfg.real, cfg.real_split, gcfg.input_size, augment=cfg.real_augment, seed=cfg.seed,
                                augment_cfg=cfg.augment_config())
    if cfg.train_limit is not None and cfg.train_limit < len(train_set.rgb):
        train_set = train_set.subset(slice(0, cfg.train_limit))
    if cfg.val_limit < len(fit.rgb):
        fit = fit.subset(spread_indices(len(fit.rgb), cfg.val_limit))
    name = f"real-train ({cfg.real_split}, fit)"
    if not cfg.mix_sim:
        return train_set, (len(train_set.rgb),), fit, name
    sim = load_split(Path(cfg.data_dir) / cfg.train_split, limit=cfg.mix_limit, spread=True)
    _check_train_worlds(sim, cfg.train_split)
    return _concat(train_set, sim), (len(train_set.rgb), len(sim.rgb)), fit, name


def train(
    cfg: TrainConfig,
    generator: GeneratorConfig | None = None,
    discriminator: DiscriminatorConfig | None = None,
    progress: bool = True,
    resume: bool = True,
) -> TrainResult:
    """Train (or resume) a run; see the module docstring. Returns where it stopped."""
    run = Path(cfg.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    last_path, best_path, log_path = run / "last.pt", run / "best.pt", run / "log.jsonl"
    torch.set_num_threads(cfg.threads)

    ckpt: dict[str, Any] | None = None
    if resume and last_path.exists():
        ckpt = load_checkpoint(last_path, kinds=("train",))
        stored = config_from_dict(TrainConfig, ckpt["train_config"], f"{last_path}: train_config")
        cfg = replace(stored, **{k: getattr(cfg, k) for k in _RUN_LENGTH_FIELDS})
        gcfg = config_from_dict(GeneratorConfig, ckpt["generator_config"], f"{last_path}: generator_config")
        dcfg = config_from_dict(DiscriminatorConfig, ckpt["discriminator_config"],
                                f"{last_path}: discriminator_config")
        torch.set_num_threads(cfg.threads)
    else:
        torch.manual_seed(cfg.seed)
        gcfg = generator or GeneratorConfig()
        dcfg = discriminator or DiscriminatorConfig()

    init: dict[str, Any] | None = None
    init_source = cfg.finetune_from or cfg.init_from
    if ckpt is None and init_source:
        init = load_checkpoint(init_source)
        gcfg = config_from_dict(GeneratorConfig, init["generator_config"], f"{init_source}: generator_config")
        if "discriminator_config" in init:
            dcfg = config_from_dict(DiscriminatorConfig, init["discriminator_config"],
                                    f"{init_source}: discriminator_config")

    gen = UNetGenerator(gcfg)
    disc = PatchDiscriminator(dcfg)
    if init is not None:
        gen = generator_from_checkpoint(init, str(init_source))  # fp16 weights come back fp32
        if "discriminator" in init:
            disc.load_state_dict(init["discriminator"])
    frozen = cfg.finetune_from is not None and cfg.freeze == "encoder"
    g_params = freeze_encoder(gen) if frozen else list(gen.parameters())
    opt_g = torch.optim.Adam(g_params, lr=cfg.lr, betas=(cfg.beta1, cfg.beta2))
    opt_d = torch.optim.Adam(disc.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2))

    step, elapsed0 = 0, 0.0
    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {}
    if ckpt is not None:
        try:
            gen.load_state_dict(ckpt["generator"])
            disc.load_state_dict(ckpt["discriminator"])
            opt_g.load_state_dict(ckpt["opt_g"])
            opt_d.load_state_dict(ckpt["opt_d"])
        except (KeyError, RuntimeError, ValueError) as err:
            raise DepthCheckpointError(f"{last_path}: cannot resume: {err}") from err
        step, elapsed0 = int(ckpt["step"]), float(ckpt["elapsed_s"])
        history, best = list(ckpt.get("history", [])), dict(ckpt.get("best", {}))
        torch.set_rng_state(ckpt["torch_rng"])

    train_set, part_sizes, val_set, val_name = _training_data(cfg, gcfg)
    takes = mix_takes(cfg.batch_size, cfg.mix_sim)[: len(part_sizes)]
    bs = sum(min(t, n) for t, n in zip(takes, part_sizes, strict=True))
    near_t = float(normalize_depth(torch.tensor(cfg.near_depth_m), gcfg))  # threshold in the output space
    grid_idx = spread_indices(len(val_set.rgb), min(6, len(val_set.rgb)))  # first and last view included

    def checkpoint(elapsed: float) -> dict[str, Any]:
        val = evaluate_generator(gen, val_set, disc, threads=cfg.threads)
        record = {"event": "eval", "step": step, "elapsed_s": round(elapsed, 1), "split": val_name, **val}
        history.append(record)
        _log(log_path, record)
        grid = sample_grid(gen, val_set, grid_idx)
        (run / "samples").mkdir(exist_ok=True)
        for name in (f"step-{step:07d}.png", "latest.png"):
            cv2.imwrite(str(run / "samples" / name), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        improved = not best or val["delta1"] > best.get("delta1", -math.inf)
        if improved:
            best.clear()
            best.update({"step": step, "delta1": val["delta1"], "l1_m": val["l1_m"], "abs_rel": val["abs_rel"]})
        state = {
            "format": FORMAT, "version": VERSION, "kind": "train",
            "generator_config": config_to_dict(gcfg), "discriminator_config": config_to_dict(dcfg),
            "train_config": config_to_dict(cfg),
            "generator": gen.state_dict(), "discriminator": disc.state_dict(),
            "opt_g": opt_g.state_dict(), "opt_d": opt_d.state_dict(),
            "step": step, "elapsed_s": elapsed, "torch_rng": torch.get_rng_state(),
            "history": history, "best": dict(best),
        }  # fmt: skip
        save_atomic(state, last_path)
        if improved:
            save_atomic(state, best_path)
        _set_train_mode(gen, disc, frozen)
        return val

    def done(elapsed: float) -> bool:
        return elapsed >= cfg.budget_s or (cfg.max_steps is not None and step >= cfg.max_steps)

    t_start = time.perf_counter()
    elapsed = elapsed0
    evals = [h for h in history if h.get("event") == "eval"]
    val: dict[str, Any] = dict(evals[-1]) if evals else {}
    if done(elapsed):
        return TrainResult(run, step, elapsed, last_path, best_path if best_path.exists() else None, val)
    _set_train_mode(gen, disc, frozen)
    sums = {"g_l1": 0.0, "g_gan": 0.0, "d_loss": 0.0}
    count, t_log, t_ckpt = 0, time.perf_counter(), time.perf_counter()
    bar = tqdm(total=int(cfg.budget_s), initial=int(min(elapsed, cfg.budget_s)), unit="s", disable=not progress,
               desc=f"train depth {run.name}", dynamic_ncols=True, file=sys.stderr)
    with _Stop() as stop:
        try:
            while not done(elapsed) and not stop.requested:
                batch_idx = mixed_indices(step, part_sizes, takes, cfg.seed)
                x, y = batch_tensors(train_set, batch_idx, gcfg)
                seen = batch_valid(train_set, batch_idx)
                lr = learning_rate(cfg.lr, elapsed, cfg.budget_s, cfg.lr_decay_start)
                for opt in (opt_g, opt_d):
                    for group in opt.param_groups:
                        group["lr"] = lr
                fake = gen(x)
                opt_d.zero_grad(set_to_none=True)
                d_losses = discriminator_loss(disc(x, real_pair_depth(y, fake.detach(), seen)), disc(x, fake.detach()))
                d_losses.total.backward()
                opt_d.step()
                opt_g.zero_grad(set_to_none=True)
                weights = near_pixel_weights(y, near_t, cfg.near_weight) if cfg.near_weight > 0 else None
                if seen is not None:
                    weights = seen if weights is None else weights * seen
                g_losses = generator_loss(disc(x, fake), fake, y, cfg.lambda_l1, weights)
                g_losses.total.backward()
                opt_g.step()
                step += 1
                sums["g_l1"] += float(g_losses.l1.detach())
                sums["g_gan"] += float(g_losses.gan.detach())
                sums["d_loss"] += float(d_losses.total.detach())
                count += 1
                now = time.perf_counter()
                new_elapsed = elapsed0 + (now - t_start)
                bar.update(int(min(new_elapsed, cfg.budget_s)) - int(min(elapsed, cfg.budget_s)))
                elapsed = new_elapsed
                if step % cfg.log_every == 0:
                    rec = {"event": "train", "step": step, "elapsed_s": round(elapsed, 1), "lr": lr,
                           **{k: v / count for k, v in sums.items()},
                           "samples_per_s": count * bs / max(1e-9, now - t_log)}
                    history.append(rec)
                    _log(log_path, rec)
                    bar.set_postfix(step=step, l1=f"{rec['g_l1']:.4f}", d=f"{rec['d_loss']:.3f}")
                    sums = dict.fromkeys(sums, 0.0)
                    count, t_log = 0, now
                if now - t_ckpt >= cfg.checkpoint_every_s:
                    val = checkpoint(elapsed)
                    t_ckpt = time.perf_counter()
        except KeyboardInterrupt:
            log.warning("train depth: interrupted; writing a final checkpoint")  # Ctrl-C ends a run, resumably
        finally:
            bar.close()
        val = checkpoint(elapsed)
    return TrainResult(run, step, elapsed, last_path, best_path if best_path.exists() else None, val)


def ship_generator(
    source: str | Path, dest: str | Path = "models/weights/depth_g.pt", half: bool = True,
    command: str | None = None,
) -> Path:
    """Write the generator of a training checkpoint as a ``kind = "generator"`` file (fp16 by default).

    ``meta`` records the training command, seed, steps, training time, data, the training losses and
    the last validation metrics of the source checkpoint.
    """
    src = load_checkpoint(source, kinds=("train",))
    gen = generator_from_checkpoint(src, str(source))
    tcfg = src["train_config"]
    evals = [h for h in src.get("history", []) if h.get("event") == "eval"]
    meta = {
        "source": str(source),
        "command": command or _train_command(tcfg),
        "seed": tcfg.get("seed"),
        "step": src["step"],
        "train_time_s": round(float(src["elapsed_s"]), 1),
        "threads": tcfg.get("threads"),
        "data_dir": tcfg.get("data_dir"),
        "train_split": tcfg.get("train_split"),
        "finetune_from": tcfg.get("finetune_from"),
        "init_from": tcfg.get("init_from"),
        "freeze": tcfg.get("freeze", "encoder") if tcfg.get("finetune_from") else None,
        "real": list(tcfg.get("real") or []),
        "real_split": tcfg.get("real_split") if tcfg.get("real") else None,
        "train_losses": training_losses(src.get("history", [])),
        "val": {k: v for k, v in evals[-1].items() if k != "event"} if evals else None,
        "data": _data_summary(tcfg),
        "best": src.get("best"),
        "shipped_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "dtype": "float16" if half else "float32",
    }
    return save_atomic(generator_checkpoint(gen, meta, half=half), dest)


def _data_summary(tcfg: dict[str, Any]) -> dict[str, Any] | None:
    """Count, seed and worlds of the training split (None when its folder is not here)."""
    try:
        m = read_manifest(Path(str(tcfg.get("data_dir"))) / str(tcfg.get("train_split")))
    except DepthDatasetError:
        return None
    return {"split": m["split"], "count": m["count"], "seed": m.get("seed"), "size": m["size"], "worlds": m["worlds"],
            "export_command": f"uav-oa dataset depth --out {tcfg.get('data_dir')} --seed {m.get('seed')}"}


def _train_command(tcfg: dict[str, Any]) -> str:
    parts = ["uav-oa train depth", f"--data {tcfg.get('data_dir')}", f"--run-dir {tcfg.get('run_dir')}",
             f"--budget-min {float(tcfg.get('budget_s', 0)) / 60:g}", f"--seed {tcfg.get('seed')}",
             f"--threads {tcfg.get('threads')}", f"--batch {tcfg.get('batch_size')}"]
    if tcfg.get("lr") is not None and float(tcfg["lr"]) != TrainConfig.lr:
        parts.append(f"--lr {float(tcfg['lr']):g}")
    if tcfg.get("finetune_from"):
        parts.append(f"--finetune {tcfg['finetune_from']}")
        if tcfg.get("freeze", "encoder") != "encoder":
            parts.append(f"--freeze {tcfg['freeze']}")
    if tcfg.get("real"):
        parts.append("--real " + " ".join(tcfg["real"]) + f" --split {tcfg.get('real_split')}")
        if int(tcfg.get("real_augment") or 0):
            parts.append(f"--real-augment {int(tcfg['real_augment'])}")
            zoom = tuple(float(z) for z in tcfg.get("real_augment_zoom") or RealAugmentConfig.zoom)
            if zoom != RealAugmentConfig.zoom:
                parts.append(f"--real-augment-zoom {zoom[0]:g} {zoom[1]:g}")
            if tcfg.get("real_augment_camera"):
                parts.append("--real-augment-camera")
            crop = float(tcfg.get("real_augment_crop") or RealAugmentConfig.crop)
            if crop != RealAugmentConfig.crop:
                parts.append(f"--real-augment-crop {crop:g}")
        if float(tcfg.get("mix_sim") or 0.0):
            parts.append(f"--mix-sim {float(tcfg['mix_sim']):g} --mix-limit {int(tcfg.get('mix_limit') or 0)}")
    if tcfg.get("init_from"):
        parts.append(f"--init-from {tcfg['init_from']}")
    if tcfg.get("lr_decay_start") is not None:
        parts.append(f"--lr-decay-start {tcfg['lr_decay_start']:g}")
    if float(tcfg.get("near_weight") or 0.0) > 0:
        parts.append(f"--near-weight {float(tcfg['near_weight']):g} --near-depth-m {float(tcfg['near_depth_m']):g}")
    return " ".join(parts)
