"""``uav-oa dataset depth``: which splits are exported, and exporting them into the format of
:mod:`models.depth.dataset` from the views of :mod:`models.depth.views` (or, randomised, of
:mod:`models.depth.randomized_views`), resuming an export that stopped.

Randomised splits (``uav-oa dataset depth --randomize``, :func:`randomized_splits`): the same
viewpoints, with materials, lights, camera effects and the field of view drawn per pair and each
image mapped into the network's camera as a real image is (:mod:`models.depth.randomized_views`).

Deterministic: view ``k`` of world ``w`` in a split depends only on ``(seed, split name, w, k)`` (and
the configs), not on how many views are exported, so a smaller export is a prefix of a larger one.

Default splits (:func:`default_splits`): ``train`` Depth-01..28 x 1000 = 28,000 augmented pairs;
``val`` Depth-01..28 x 50 = 1,400 held-out views; ``shift_train`` Shift-01..04 x 1000 = 4,000
augmented pairs (fine-tuning); ``shift_test`` Shift-01..04 x 150 = 600 held-out views; ``test``
Env-1..6 x 200 = 1,200 views (metrics only; never trained on). At 128x128 the 35,200 pairs are
2.9 GB uncompressed, about 1 GB as compressed shards; the export takes about 6.5 min on this
machine (31,000 pairs of 24 Depth-* worlds: 5.8 min).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

from tqdm import tqdm

from flight.camera import CameraModel
from models.depth.augment import AugmentConfig
from models.depth.dataset import TEST_WORLDS, SplitWriter
from models.depth.errors import DepthDatasetError
from models.depth.randomize import RandomizeConfig
from models.depth.randomized_views import randomized_views, split_meta
from models.depth.views import View, ViewpointConfig, view_rng, world_views
from sim.worlds.catalog import world_names


@dataclass(frozen=True)
class SplitSpec:
    """One exported split."""

    name: str
    worlds: tuple[str, ...]
    per_world: int
    augment: bool


@dataclass(frozen=True)
class ExportConfig:
    """What ``uav-oa dataset depth`` writes."""

    out_dir: str = "runs/depth-data"
    """Root folder; each split goes to ``<out_dir>/<split>/``."""
    seed: int = 0
    size: int = 128
    """Side of the square pairs (pixels): the generator's input size."""
    shard_size: int = 1000
    """Pairs per ``.npz`` shard."""
    splits: tuple[SplitSpec, ...] = field(default_factory=lambda: default_splits())
    viewpoints: ViewpointConfig = field(default_factory=ViewpointConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    compress: bool = True
    """``np.savez_compressed`` (about half the size; loading takes a few seconds more)."""
    randomize: RandomizeConfig | None = None
    """Render every split with this randomisation (:mod:`models.depth.randomized_views`); None: the plain export."""


def default_splits(
    train_per_world: int = 1000, val_per_world: int = 50, shift_per_world: int = 1000,
    shift_test_per_world: int = 150, test_per_world: int = 200,
) -> tuple[SplitSpec, ...]:
    """The standard splits (module docstring); per-world counts adjustable."""
    depth, shift = world_names("depth"), world_names("shift")
    return (
        SplitSpec("train", depth, train_per_world, True),
        SplitSpec("val", depth, val_per_world, False),
        SplitSpec("shift_train", shift, shift_per_world, True),
        SplitSpec("shift_test", shift, shift_test_per_world, False),
        SplitSpec("test", TEST_WORLDS, test_per_world, False),
    )


def randomized_splits(train_per_world: int = 1000, val_per_world: int = 50,
                      test_per_world: int = 200) -> tuple[SplitSpec, ...]:
    """The randomised split set (``uav-oa dataset depth --randomize``): ``train`` (Depth-*, flipped half
    the time), ``val`` (Depth-*, held out) and ``test`` (Env-1..6, metrics only), the plain splits'
    viewpoints with randomised appearance, camera and effects."""
    depth = world_names("depth")
    return (SplitSpec("train", depth, train_per_world, True), SplitSpec("val", depth, val_per_world, False),
            SplitSpec("test", TEST_WORLDS, test_per_world, False))


def _config_dict(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(json.dumps(asdict(obj)))
    return out


def export_split(cfg: ExportConfig, spec: SplitSpec, progress: bool = True, fresh: bool = False,
                 runner: SplitRunner | None = None) -> Path:
    """Write one split; returns its manifest path. A split folder of the same settings is resumed where it
    stopped (or left as it is when complete; see :class:`SplitWriter`); ``fresh`` replaces it instead. With
    ``runner`` the pairs are rendered there (a Ray cluster) and written here in the same order."""
    camera = CameraModel()
    rcfg = cfg.randomize
    meta: dict[str, Any] = {
        "per_world": spec.per_world,
        "seed": cfg.seed,
        "pair_size": cfg.size,
        "augmented": spec.augment,
        "camera": _config_dict(camera),
        "viewpoints": _config_dict(cfg.viewpoints),
        "augment": _config_dict(cfg.augment) if spec.augment and rcfg is None else None,
    }
    if rcfg is not None:
        meta.update(split_meta(rcfg))
    writer = SplitWriter(Path(cfg.out_dir) / spec.name, spec.name, spec.worlds, cfg.shard_size, cfg.compress,
                         resume=not fresh, **meta)
    if writer.complete:
        if progress:
            print(f"depth data {spec.name}: complete ({writer.count} pairs), kept", file=sys.stderr)
        return writer.close()
    start, total = writer.count, spec.per_world * len(spec.worlds)
    if start and progress:
        print(f"depth data {spec.name}: resuming after {start} of {total} pairs", file=sys.stderr)
    bar = tqdm(total=total, initial=start, desc=f"depth data {spec.name}", unit="pair", disable=not progress,
               dynamic_ncols=True)
    if runner is not None:
        runner.export_split(cfg, spec, writer, start, bar)
    else:
        for wi, view in _views_after(cfg, spec, start, camera):
            write_view(writer, wi, view)
            bar.update(1)
    bar.close()
    return writer.close()


def world_views_of(cfg: ExportConfig, spec: SplitSpec, wi: int, start: int, stop: int,
                   camera: CameraModel | None = None) -> Iterator[View]:
    """Views ``start .. stop-1`` of world ``wi`` of ``spec``: the same pairs however the world's views are cut
    (view ``k`` depends on the seed, the split, the world and ``k`` alone). The local export and a Ray task
    (:mod:`models.cluster.depth_tasks`) both render through here."""
    camera = camera or CameraModel()
    name = spec.worlds[wi]
    rng = view_rng(cfg.seed, spec.name, wi)
    aug = cfg.augment if spec.augment else None
    if cfg.randomize is None:
        return iter(world_views(name, stop, rng, cfg.size, aug, cfg.viewpoints, camera, start=start))
    return iter(randomized_views(name, stop, rng, cfg.randomize, seed=cfg.seed, split=spec.name, world_index=wi,
                                 size=cfg.size, flip=spec.augment, augment=aug, viewpoints=cfg.viewpoints,
                                 camera=camera, start=start))


def _views_after(cfg: ExportConfig, spec: SplitSpec, start: int, camera: CameraModel) -> Iterator[tuple[int, View]]:
    """``(world index, view)`` of the split's pairs after the first ``start``, in the split's order."""
    for wi in range(len(spec.worlds)):
        first = wi * spec.per_world
        if first + spec.per_world <= start:
            continue
        for view in world_views_of(cfg, spec, wi, max(0, start - first), spec.per_world, camera):
            yield wi, view


def write_view(writer: SplitWriter, wi: int, view: View) -> None:
    """One view of world ``wi`` into the split."""
    writer.add(view.rgb, view.depth_m, wi, view.pose, view.kind, view.aug, view.surface, view.extra)


class SplitRunner(Protocol):
    """Renders a split's pairs elsewhere (a Ray cluster: :class:`models.cluster.depth_tasks.RaySplitRunner`) and
    writes them through ``writer`` in the split's order, the ``start`` first ones being there already."""

    def export_split(self, cfg: ExportConfig, spec: SplitSpec, writer: SplitWriter, start: int, bar: Any) -> None:
        """Write every pair after ``start``, updating ``bar``."""


def export_dataset(
    cfg: ExportConfig, progress: bool = True, only: Sequence[str] | None = None, fresh: bool = False,
    runner: SplitRunner | None = None,
) -> dict[str, Path]:
    """Write every split of ``cfg`` (or those named in ``only``), resuming or (``fresh``) replacing each;
    returns the manifest paths."""
    names = [s.name for s in cfg.splits]
    if only:
        unknown = set(only) - set(names)
        if unknown:
            raise DepthDatasetError(f"unknown split(s) {sorted(unknown)}; splits: {', '.join(names)}")
    return {s.name: export_split(cfg, s, progress, fresh, runner) for s in cfg.splits if not only or s.name in only}
