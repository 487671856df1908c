"""RGB-D pairs from the simulated worlds, as a flying drone's camera sees them (``uav-oa dataset depth``).

Viewpoints. In each world the camera (the shared :class:`flight.camera.CameraModel`, 320x240 native,
90 deg HFOV, 0.1 m ahead of the centre) is placed at heights ``U(0.9, 1.5)`` m, random yaw, roll and
pitch ``N(0, 2.5 deg)`` clipped to +-6 deg (a multirotor tilts to accelerate), with the drone's
centre at least 0.35 m from every obstacle (people included) and inside the world's enclosure
(eight horizontal rays must all hit a wall). Three kinds, mixed 40/30/30 %:

* ``free``: anywhere in the free space;
* ``near``: the same with 0.35-1.0 m clearance (close to walls, crates, poles, tables, people);
* ``look``: 0.5-4 m from a random non-wall obstacle or a person, facing it (+-15 deg).

People walk 0.2-2 s between two views of a world, so they are seen in many places.

Each view is rendered at the native size and resized to ``size x size`` exactly as the estimator
preprocesses camera frames (RGB area-averaged; depth nearest-neighbour), the squash that keeps
both FOVs (:meth:`CameraModel.resized`). Augmented splits apply :mod:`models.depth.augment` (the
paper's random flip, jitter, brightness, saturation, contrast, sharpness) to every view, each view
once (the paper augments offline too); held-out splits are never augmented.

On disk (``<root>/<split>/``):

* ``manifest.json``: ``format = "uav-oa-depth-rgbd"``, ``version = 1``, ``split``, ``count``,
  ``size`` ``[H, W]``, ``worlds``, ``per_world``, ``seed``, ``augmented``, the camera, viewpoint and
  augmentation configs, and ``shards``: ``[{"file", "count", "sha256"}]`` (sha256 of the shard's
  ``rgb`` bytes then ``depth_mm`` bytes, so a same-seed export can be checked bit for bit);
* ``shard-00000.npz`` ...: ``rgb`` uint8 (N, H, W, 3) sRGB; ``depth_mm`` uint16 (N, H, W) planar
  depth in millimetres, ``0`` = no return within 10 m (``inf``), values below 300 nearer than the
  sensor's minimum (both invalid for metrics); ``world`` int16 (N,) index into ``worlds``; ``pose``
  float32 (N, 6) drone ``x, y, z, roll, pitch, yaw`` (m, rad, ENU); ``kind`` uint8 (N,) 0 free,
  1 near, 2 look; ``aug`` float32 (N, 8) ``flip, scale, crop_x, crop_y, brightness, contrast,
  saturation, sharpness``; ``surface`` uint8 (N, H, W), what each pixel sees
  (:data:`sim.surfaces.SURFACES`: 0 none, 1 floor, 2 ceiling, 3 wall, 4 obstacle, 5 person; through
  the same resize, crop and flip as the depth). ``surface`` is optional (exports before session 9 lack
  it; :func:`load_split` then gives ``None``) and outside the sha256, so older shards still verify.

Deterministic: view ``k`` of world ``w`` in a split depends only on ``(seed, split name, w, k)`` (and
the configs), not on how many views are exported, so a smaller export is a prefix of a larger one.

Default splits (:func:`default_splits`): ``train`` Depth-01..28 x 1000 = 28,000 augmented pairs;
``val`` Depth-01..28 x 50 = 1,400 held-out views; ``shift_train`` Shift-01..04 x 1000 = 4,000
augmented pairs (fine-tuning); ``shift_test`` Shift-01..04 x 150 = 600 held-out views; ``test``
Env-1..6 x 200 = 1,200 views (metrics only; never trained on). At 128x128 the 35,200 pairs are
2.9 GB uncompressed, about 1 GB as compressed shards; the export takes about 6.5 min on this
machine (31,000 pairs of the 24 Depth-* worlds of sessions 2-5: 5.8 min).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from flight.camera import CameraModel
from models.depth.augment import IDENTITY, AugmentConfig, AugmentParams, augment_pair, draw_params, geometric_labels
from models.depth.errors import DepthDatasetError

FORMAT = "uav-oa-depth-rgbd"
VERSION = 1
KINDS = ("free", "near", "look")
TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")

U8 = npt.NDArray[np.uint8]
U16 = npt.NDArray[np.uint16]
F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class ViewpointConfig:
    """Where the camera is put."""

    height_m: tuple[float, float] = (0.9, 1.5)
    """Range of the drone's centre height (m)."""
    tilt_sd_deg: float = 2.5
    """Standard deviation of roll and pitch (deg)."""
    max_tilt_deg: float = 6.0
    """Roll and pitch are clipped to +- this (deg)."""
    min_clearance_m: float = 0.35
    """Least distance from the drone's centre to any obstacle (m)."""
    near_clearance_m: float = 1.0
    """``near`` views have a clearance of at most this (m)."""
    look_distance_m: tuple[float, float] = (0.5, 4.0)
    """Range of the distance to the obstacle a ``look`` view faces (m, from its nearest surface)."""
    look_yaw_sd_deg: float = 15.0
    """How far a ``look`` view may point off its target (deg, 1 sd)."""
    kind_weights: tuple[float, float, float] = (0.4, 0.3, 0.3)
    """Mix of ``free``, ``near`` and ``look`` views."""
    walk_s: tuple[float, float] = (0.2, 2.0)
    """People walk this long (s) between two views."""
    max_tries: int = 400
    """Rejection-sampling attempts per view before falling back to a ``free`` view."""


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


def default_splits(
    train_per_world: int = 1000, val_per_world: int = 50, shift_per_world: int = 1000,
    shift_test_per_world: int = 150, test_per_world: int = 200,
) -> tuple[SplitSpec, ...]:
    """The standard splits (module docstring); per-world counts adjustable."""
    from sim.worlds.catalog import world_names

    depth, shift = world_names("depth"), world_names("shift")
    return (
        SplitSpec("train", depth, train_per_world, True),
        SplitSpec("val", depth, val_per_world, False),
        SplitSpec("shift_train", shift, shift_per_world, True),
        SplitSpec("shift_test", shift, shift_test_per_world, False),
        SplitSpec("test", TEST_WORLDS, test_per_world, False),
    )


class View(NamedTuple):
    """One exported pair and where it came from."""

    rgb: U8
    """(S, S, 3) uint8."""
    depth_m: F32
    """(S, S) float32 metres, ``inf`` beyond range."""
    pose: tuple[float, float, float, float, float, float]
    """Drone x, y, z, roll, pitch, yaw."""
    kind: int
    aug: AugmentParams
    surface: U8
    """(S, S) uint8 labels (:mod:`sim.surfaces`), aligned with ``depth_m``."""


class DepthSplit(NamedTuple):
    """A loaded split (all in memory)."""

    rgb: U8
    """(N, S, S, 3) uint8."""
    depth_mm: U16
    """(N, S, S) uint16 millimetres, 0 = no return."""
    world: npt.NDArray[np.int16]
    """(N,) index into ``manifest["worlds"]``."""
    manifest: dict[str, Any]
    surface: U8 | None = None
    """(N, S, S) uint8 per-pixel labels (:mod:`sim.surfaces`), or None for a split exported without them."""


# ---- depth encoding ---------------------------------------------------------------------------


def depth_m_to_mm(depth_m: npt.ArrayLike) -> U16:
    """Metres -> uint16 millimetres; ``inf``/NaN (no return) -> 0, beyond 65.535 m clipped."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.where(np.isfinite(d), np.rint(d * 1000.0), 0.0)
    return np.asarray(np.clip(mm, 0, 65535), dtype=np.uint16)


def depth_mm_to_m(depth_mm: npt.ArrayLike) -> F32:
    """uint16 millimetres -> float32 metres; 0 -> ``inf`` (no return)."""
    mm = np.asarray(depth_mm)
    m = mm.astype(np.float32) / np.float32(1000.0)
    return np.asarray(np.where(mm == 0, np.float32(np.inf), m), dtype=np.float32)


# ---- viewpoints -------------------------------------------------------------------------------


def view_rng(seed: int, split: str, world_index: int) -> np.random.Generator:
    """The generator of every draw for world ``world_index`` of split ``split`` (views are deterministic)."""
    return np.random.default_rng([seed, zlib.crc32(split.encode("utf-8")), world_index])


def _inside(sw: Any, point: npt.NDArray[np.float64]) -> bool:
    """Eight horizontal rays from ``point`` all hit an obstacle: inside the enclosure."""
    from sim.raycast import cast_ray

    no_planes = np.zeros((0, 7), dtype=np.float64)
    for k in range(8):
        a = k * math.pi / 4.0
        hit = cast_ray(sw.grid, sw.crowd.primitives, no_planes, point, np.array([math.cos(a), math.sin(a), 0.0]),
                       500.0)
        if not math.isfinite(hit.t):
            return False
    return True


def _look_targets(world: Any) -> list[tuple[float, float, float]]:
    """(x, y, radius) of the static non-wall obstacles a ``look`` view may face."""
    out: list[tuple[float, float, float]] = []
    for b in world.boxes:
        if b.kind != "wall" and max(b.size[0], b.size[1]) < 4.0:
            out.append((b.center[0], b.center[1], 0.5 * math.hypot(b.size[0], b.size[1])))
    for c in world.cylinders:
        out.append((c.center[0], c.center[1], c.radius))
    return out


def _sample_pose(
    sw: Any, targets: list[tuple[float, float, float]], rng: np.random.Generator, cfg: ViewpointConfig
) -> tuple[tuple[float, float, float, float, float, float], int]:
    x0, x1, y0, y1 = sw.world.bounds()
    w = np.asarray(cfg.kind_weights, dtype=np.float64)
    kind = int(rng.choice(3, p=w / w.sum()))
    tilt = math.radians(cfg.tilt_sd_deg)
    lim = math.radians(cfg.max_tilt_deg)
    for attempt in range(cfg.max_tries * 2):
        k = kind if attempt < cfg.max_tries else 0
        z = float(rng.uniform(*cfg.height_m))
        if k == 2:
            people = sw.crowd.positions
            n_people = len(people)
            if n_people == 0 and not targets:
                k = 0
            else:
                pick = int(rng.integers(n_people + len(targets)))
                if pick < n_people:
                    tx, ty, tr = float(people[pick, 0]), float(people[pick, 1]), 0.25
                else:
                    tx, ty, tr = targets[pick - n_people]
                phi = float(rng.uniform(-math.pi, math.pi))
                r = tr + float(rng.uniform(*cfg.look_distance_m))
                x, y = tx + r * math.cos(phi), ty + r * math.sin(phi)
                yaw = phi + math.pi + float(rng.normal(0.0, math.radians(cfg.look_yaw_sd_deg)))
        if k != 2:
            x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
            yaw = float(rng.uniform(-math.pi, math.pi))
        p = np.array([x, y, z], dtype=np.float64)
        d = sw.distance_to_obstacle(p)
        if d < cfg.min_clearance_m or (k == 1 and d > cfg.near_clearance_m):
            continue
        if not _inside(sw, p):
            continue
        roll = float(np.clip(rng.normal(0.0, tilt), -lim, lim))
        pitch = float(np.clip(rng.normal(0.0, tilt), -lim, lim))
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        return (x, y, z, roll, pitch, yaw), k
    raise DepthDatasetError(f"{sw.world.name}: no viewpoint with {cfg.min_clearance_m} m clearance found")


def world_views(
    world_name: str,
    n: int,
    rng: np.random.Generator,
    size: int = 128,
    augment: AugmentConfig | None = None,
    viewpoints: ViewpointConfig | None = None,
    camera: CameraModel | None = None,
) -> Iterator[View]:
    """``n`` views of one world (augmented when ``augment`` is given), drawn from ``rng``."""
    from sim.raycast import hit_buffers, render_rgbd
    from sim.simworld import SimulatedWorld
    from sim.surfaces import static_surfaces, surface_labels
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    vcfg = viewpoints or ViewpointConfig()
    world = load_world(world_path(world_name))
    with SimulatedWorld(world, camera=camera) as sw:
        cam = sw.camera
        rays = sw.rays(cam.width, cam.height)
        targets = _look_targets(world)
        static = static_surfaces(world)
        ids, geo = hit_buffers(cam.height, cam.width)  # every pixel is rewritten by each render
        sw.reset_people(rng)
        for _ in range(n):
            sw.crowd.step(float(rng.uniform(*vcfg.walk_s)), rng)
            pose, kind = _sample_pose(sw, targets, rng, vcfg)
            origin, rot = cam.pose_in_world(pose[:3], pose[3], pose[4], pose[5])
            rgb, depth = render_rgbd(sw.grid, sw.crowd.primitives, sw.planes, sw.light, origin, rot, rays,
                                     cam.max_depth_m, (ids, geo))
            params = draw_params(rng, augment) if augment is not None else IDENTITY
            r, d = augment_pair(rgb, depth, size, params)
            labels = geometric_labels(surface_labels(ids[..., 0], ids[..., 1], static), size, params)
            yield View(r, d, pose, kind, params, labels)


# ---- export -----------------------------------------------------------------------------------


def _shard_hash(rgb: U8, depth_mm: U16) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(rgb).tobytes())
    h.update(np.ascontiguousarray(depth_mm).tobytes())
    return h.hexdigest()


def _aug_row(p: AugmentParams) -> list[float]:
    return [float(p.flip), p.scale, p.crop_x, p.crop_y, p.brightness, p.contrast, p.saturation, p.sharpness]


def _config_dict(obj: Any) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(json.dumps(asdict(obj)))
    return out


def _write_json_atomic(obj: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


class SplitWriter:
    """Writes a split folder shard by shard; :meth:`close` writes the manifest (a context manager).

    Anything in this format can be written with it (e.g. real RGB-D images for fine-tuning):
    ``with SplitWriter(dir, "mine", worlds=("office",)) as w: w.add(rgb, depth_m)``.
    """

    def __init__(
        self, split_dir: str | os.PathLike[str], split: str, worlds: Sequence[str], shard_size: int = 1000,
        compress: bool = True, **meta: Any,
    ) -> None:
        self.dir = Path(split_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        for old in self.dir.glob("shard-*.npz"):
            old.unlink()
        (self.dir / "manifest.json").unlink(missing_ok=True)
        self.split, self.worlds, self.meta = split, tuple(worlds), meta
        self.shard_size, self.compress = shard_size, compress
        self.shards: list[dict[str, Any]] = []
        self.count = 0
        self.size: tuple[int, int] | None = None
        self._t0 = time.perf_counter()
        self._no_surface = True
        keys = ("rgb", "depth_mm", "world", "pose", "kind", "aug", "surface")
        self._buf: dict[str, list[Any]] = {k: [] for k in keys}

    def __enter__(self) -> SplitWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()

    def add(
        self, rgb: U8, depth_m: npt.ArrayLike, world: int = 0,
        pose: Sequence[float] = (0.0,) * 6, kind: int = 0, aug: AugmentParams = IDENTITY,
        surface: npt.ArrayLike | None = None,
    ) -> None:
        """One pair: RGB uint8 (H, W, 3) and depth in metres (H, W), ``inf`` = no return; optionally its
        (H, W) surface labels (every pair of a split, or none)."""
        d = np.asarray(depth_m, dtype=np.float32)
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or d.shape != rgb.shape[:2]:
            raise DepthDatasetError(f"a pair needs uint8 RGB (H, W, 3) and depth (H, W), got {rgb.shape} "
                                    f"{rgb.dtype} and {d.shape}")
        hw = (int(rgb.shape[0]), int(rgb.shape[1]))
        if self.size is None:
            self.size = hw
        elif hw != self.size:
            raise DepthDatasetError(f"every pair of a split has one size; got {hw} after {self.size}")
        labels = None if surface is None else np.asarray(surface)
        if labels is not None and (labels.shape != hw or labels.dtype != np.uint8):
            raise DepthDatasetError(f"surface labels must be uint8 {hw}, got {labels.dtype} {labels.shape}")
        if self.count and (labels is None) != self._no_surface:
            raise DepthDatasetError("surface labels are given for every pair of a split or for none")
        self._no_surface = labels is None
        b = self._buf
        b["rgb"].append(rgb)
        b["depth_mm"].append(depth_m_to_mm(d))
        b["world"].append(world)
        b["pose"].append(tuple(pose))
        b["kind"].append(kind)
        b["aug"].append(_aug_row(aug))
        if labels is not None:
            b["surface"].append(labels)
        self.count += 1
        if len(b["rgb"]) >= self.shard_size:
            self._flush()

    def _flush(self) -> None:
        b = self._buf
        if not b["rgb"]:
            return
        arrays: dict[str, np.ndarray] = {
            "rgb": np.stack(b["rgb"]).astype(np.uint8),
            "depth_mm": np.stack(b["depth_mm"]).astype(np.uint16),
            "world": np.asarray(b["world"], dtype=np.int16),
            "pose": np.asarray(b["pose"], dtype=np.float32),
            "kind": np.asarray(b["kind"], dtype=np.uint8),
            "aug": np.asarray(b["aug"], dtype=np.float32),
        }
        if b["surface"]:
            arrays["surface"] = np.stack(b["surface"]).astype(np.uint8)
        name = f"shard-{len(self.shards):05d}.npz"
        tmp = self.dir / f".{name}.tmp.npz"
        if self.compress:
            np.savez_compressed(tmp, allow_pickle=False, **arrays)
        else:
            np.savez(tmp, allow_pickle=False, **arrays)
        os.replace(tmp, self.dir / name)
        digest = _shard_hash(arrays["rgb"], arrays["depth_mm"])
        self.shards.append({"file": name, "count": len(b["rgb"]), "sha256": digest})
        for v in b.values():
            v.clear()

    def close(self) -> Path:
        """Write the last shard and the manifest; returns the manifest's path."""
        self._flush()
        if self.count == 0 or self.size is None:
            raise DepthDatasetError(f"{self.dir}: no pairs were added")
        manifest = {
            "format": FORMAT,
            "version": VERSION,
            "split": self.split,
            "count": self.count,
            "size": list(self.size),
            "worlds": list(self.worlds),
            "rgb": "uint8 (N, H, W, 3) sRGB",
            "depth_mm": "uint16 (N, H, W) planar depth in millimetres; 0 = no return within max_depth_m (inf); "
                        "values below min_depth_m*1000 are nearer than the sensor minimum",
            "kinds": list(KINDS),
            **self.meta,
            "shards": self.shards,
            "elapsed_s": round(time.perf_counter() - self._t0, 2),
        }
        path = self.dir / "manifest.json"
        _write_json_atomic(manifest, path)
        return path


def export_split(cfg: ExportConfig, spec: SplitSpec, progress: bool = True) -> Path:
    """Write one split; returns its manifest path. An existing split folder is replaced."""
    camera = CameraModel()
    meta = {
        "per_world": spec.per_world,
        "seed": cfg.seed,
        "augmented": spec.augment,
        "camera": _config_dict(camera),
        "viewpoints": _config_dict(cfg.viewpoints),
        "augment": _config_dict(cfg.augment) if spec.augment else None,
    }
    writer = SplitWriter(Path(cfg.out_dir) / spec.name, spec.name, spec.worlds, cfg.shard_size, cfg.compress, **meta)
    total = spec.per_world * len(spec.worlds)
    bar = tqdm(total=total, desc=f"depth data {spec.name}", unit="pair", disable=not progress, dynamic_ncols=True)
    for wi, name in enumerate(spec.worlds):
        rng = view_rng(cfg.seed, spec.name, wi)
        aug = cfg.augment if spec.augment else None
        for view in world_views(name, spec.per_world, rng, cfg.size, aug, cfg.viewpoints, camera):
            writer.add(view.rgb, view.depth_m, wi, view.pose, view.kind, view.aug, view.surface)
            bar.update(1)
    bar.close()
    return writer.close()


def export_dataset(cfg: ExportConfig, progress: bool = True, only: Sequence[str] | None = None) -> dict[str, Path]:
    """Write every split of ``cfg`` (or those named in ``only``); returns the manifest paths."""
    names = [s.name for s in cfg.splits]
    if only:
        unknown = set(only) - set(names)
        if unknown:
            raise DepthDatasetError(f"unknown split(s) {sorted(unknown)}; splits: {', '.join(names)}")
    return {s.name: export_split(cfg, s, progress) for s in cfg.splits if not only or s.name in only}


# ---- loading ----------------------------------------------------------------------------------


def read_manifest(split_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The manifest of a split folder, checked for format and completeness."""
    d = Path(split_dir)
    path = d / "manifest.json"
    if not path.is_file():
        raise DepthDatasetError(f"{d} is not an exported depth split (no manifest.json); run `uav-oa dataset depth`")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise DepthDatasetError(f"{path}: unreadable manifest: {err}") from err
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or manifest.get("version") != VERSION:
        raise DepthDatasetError(f"{path}: not a {FORMAT} v{VERSION} manifest")
    for shard in manifest.get("shards", []):
        if not (d / shard["file"]).is_file():
            raise DepthDatasetError(f"{d}: shard {shard['file']} listed in the manifest is missing")
    return manifest


def spread_indices(total: int, count: int) -> npt.NDArray[np.int64]:
    """``count`` distinct indices evenly spaced over ``range(total)``, first and last included."""
    if not 0 < count <= total:
        raise ValueError(f"spread_indices needs 0 < count <= total, got count={count}, total={total}")
    return np.linspace(0, total - 1, num=count).round().astype(np.int64)  # steps >= 1: rounding keeps them distinct


def load_split(
    split_dir: str | os.PathLike[str], limit: int | None = None, verify: bool = False, spread: bool = False
) -> DepthSplit:
    """Load a split into memory; ``verify`` checks the sha256s.

    ``limit`` keeps ``limit`` pairs: the first ones, or with ``spread`` ones evenly spaced over the whole
    split (a split is stored world by world, so the first pairs are the first worlds only; a
    validation subset should see every world).
    """
    d = Path(split_dir)
    manifest = read_manifest(d)
    rgbs, depths, worlds = [], [], []
    surfaces: list[U8 | None] = []
    n = 0
    for shard in manifest["shards"]:
        if limit is not None and n >= limit and not spread:
            break
        try:
            with np.load(d / shard["file"]) as z:
                rgb, depth, world = z["rgb"], z["depth_mm"], z["world"]
                surfaces.append(z["surface"] if "surface" in z.files else None)
        except (OSError, KeyError, ValueError) as err:
            raise DepthDatasetError(f"{d / shard['file']}: unreadable shard: {err}") from err
        if verify and _shard_hash(rgb, depth) != shard["sha256"]:
            raise DepthDatasetError(f"{d / shard['file']}: content does not match the manifest's sha256")
        rgbs.append(rgb)
        depths.append(depth)
        worlds.append(world)
        n += len(rgb)
    if not rgbs:
        raise DepthDatasetError(f"{d}: the split holds no pairs")
    rgb_all, depth_all, world_all = np.concatenate(rgbs), np.concatenate(depths), np.concatenate(worlds)
    labelled = [x for x in surfaces if x is not None]
    surface_all: U8 | None = np.concatenate(labelled) if len(labelled) == len(surfaces) else None
    if limit is not None and limit < len(rgb_all):
        keep = spread_indices(len(rgb_all), limit) if spread else slice(0, limit)
        rgb_all, depth_all, world_all = rgb_all[keep], depth_all[keep], world_all[keep]
        surface_all = None if surface_all is None else surface_all[keep]
    return DepthSplit(rgb_all, depth_all, world_all.astype(np.int16), manifest, surface_all)
