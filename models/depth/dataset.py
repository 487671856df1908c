"""The depth data's on-disk format: RGB-D pair splits written shard by shard (:class:`SplitWriter`, resumable)
and read back (:func:`load_split`). ``uav-oa dataset depth`` fills them from the simulated worlds
(:mod:`models.depth.export`, the views of :mod:`models.depth.views`); anything in this format can be written
with the writer (e.g. real RGB-D images for fine-tuning).

On disk (``<root>/<split>/``):

* ``manifest.json``: ``format = "uav-oa-depth-rgbd"``, ``version`` (2 for a split with a ``valid``
  mask, else 1; both are read), ``split``, ``count``, ``size`` ``[H, W]``, ``worlds``, ``per_world``,
  ``seed``, ``pair_size``, ``shard_size``, ``compressed``, ``augmented``, the camera, viewpoint and
  augmentation (or ``randomize``) configs, ``labelled``, ``extras`` (the optional arrays below), and
  ``shards``: ``[{"file", "count", "sha256"}]`` (sha256 of the shard's ``rgb`` bytes then
  ``depth_mm`` bytes, so a same-seed export can be checked bit for bit);
* ``shard-00000.npz`` ...: ``rgb`` uint8 (N, H, W, 3) sRGB; ``depth_mm`` uint16 (N, H, W) planar
  depth in millimetres, ``0`` = no return within 10 m (``inf``), values below 300 nearer than the
  sensor's minimum (both invalid for metrics); ``world`` int16 (N,) index into ``worlds``; ``pose``
  float32 (N, 6) drone ``x, y, z, roll, pitch, yaw`` (m, rad, ENU); ``kind`` uint8 (N,) 0 free,
  1 near, 2 look; ``aug`` float32 (N, 8) ``flip, scale, crop_x, crop_y, brightness, contrast,
  saturation, sharpness``; ``surface`` uint8 (N, H, W), what each pixel sees
  (:data:`sim.surfaces.SURFACES`: 0 none, 1 floor, 2 ceiling, 3 wall, 4 obstacle, 5 person; through
  the same resize, crop and flip as the depth). ``surface`` is optional (exports before 2026-12-17 lack
  it; :func:`load_split` then gives ``None``) and outside the sha256, so older shards still verify.
  Randomised splits add (also outside the sha256): ``valid`` uint8 (N, H, W), 1 where the pair's camera
  saw the pixel (around a camera narrower than the network's, 0, with ``depth_mm`` 0 and label
  ``none``: not seen, never far; :func:`load_split` gives it as ``valid``, and training leaves those
  pixels out of the L1); ``intrinsics`` float32 (N, 6) ``hfov_deg, vfov_deg, fx, fy, cx, cy`` of the
  rendered camera; ``effects`` float32 (N, 14), the camera effects
  (:data:`models.depth.camera_effects.EFFECT_COLUMNS`); :func:`load_extra` reads one of them.
* ``progress.json`` while a split is being written: the manifest so far. A second export with the same
  settings resumes after its last shard (replaying the viewpoints before it without rendering), so a
  killed export finishes with the same bytes as one that ran through; one with other settings is
  refused unless ``fresh``, and a finished split is left as it is.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from models.depth.augment import IDENTITY, AugmentParams
from models.depth.errors import DepthDatasetError

FORMAT = "uav-oa-depth-rgbd"
VERSION = 2
"""Written for a split with a ``valid`` mask (depth 0 there means "not seen", never far); 1 otherwise."""
VERSIONS = (1, 2)
"""Versions :func:`read_manifest` reads."""
PROGRESS = "progress.json"
"""A split folder's record of the shards written so far, while its export runs (resumes from it)."""
EXTRA_DTYPES: dict[str, Any] = {"valid": np.uint8, "intrinsics": np.float32, "effects": np.float32}
"""Optional per-pair arrays of a shard (every pair of a split has the same ones), outside the sha256."""
KINDS = ("free", "near", "look")
TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")

U8 = npt.NDArray[np.uint8]
U16 = npt.NDArray[np.uint16]
F32 = npt.NDArray[np.float32]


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
    valid: npt.NDArray[np.bool_] | None = None
    """(N, S, S) True where the pair's camera saw the pixel (randomised splits), or None: every pixel."""

    def subset(self, index: slice | npt.NDArray[np.intp]) -> DepthSplit:
        """The pairs at ``index`` (a slice or an index array), every per-pair array cut alike (surfaces and
        masks too) and the manifest's ``count`` with them."""
        rgb = self.rgb[index]
        return DepthSplit(rgb, self.depth_mm[index], self.world[index], {**self.manifest, "count": len(rgb)},
                          None if self.surface is None else self.surface[index],
                          None if self.valid is None else self.valid[index])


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


def _shard_hash(rgb: U8, depth_mm: U16) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(rgb).tobytes())
    h.update(np.ascontiguousarray(depth_mm).tobytes())
    return h.hexdigest()


def _aug_row(p: AugmentParams) -> list[float]:
    return [float(p.flip), p.scale, p.crop_x, p.crop_y, p.brightness, p.contrast, p.saturation, p.sharpness]


def _write_json_atomic(obj: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


class SplitWriter:
    """Writes a split folder shard by shard; :meth:`close` writes the manifest (a context manager).

    Anything in this format can be written with it (e.g. real RGB-D images for fine-tuning):
    ``with SplitWriter(dir, "mine", worlds=("office",)) as w: w.add(rgb, depth_m)``.

    Resuming (``resume=True``): after each shard the folder's :data:`PROGRESS` file lists the shards so
    far with the writer's settings (split, worlds, shard size, compression and ``meta``). A writer with
    the same settings keeps those shards and starts at :attr:`count` (the caller skips that many
    pairs); a finished split with the same settings is :attr:`complete`. Other settings are refused,
    so a resume never mixes two exports. Without ``resume`` the folder's shards are replaced.
    """

    def __init__(
        self, split_dir: str | os.PathLike[str], split: str, worlds: Sequence[str], shard_size: int = 1000,
        compress: bool = True, resume: bool = False, **meta: Any,
    ) -> None:
        self.dir = Path(split_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.split, self.worlds, self.meta = split, tuple(worlds), meta
        self.shard_size, self.compress = shard_size, compress
        self.shards: list[dict[str, Any]] = []
        self.count = 0
        self.size: tuple[int, int] | None = None
        self.complete = False
        """A finished split with these settings was found (nothing to add)."""
        self._t0 = time.perf_counter()
        self._elapsed0 = 0.0
        self._no_surface = True
        self._extra_keys: tuple[str, ...] | None = None
        keys = ("rgb", "depth_mm", "world", "pose", "kind", "aug", "surface")
        self._buf: dict[str, list[Any]] = {k: [] for k in keys}
        self._extra: dict[str, list[Any]] = {}
        if not (resume and self._resume()):
            self._clear()

    def __enter__(self) -> SplitWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()

    # ---- resuming ---------------------------------------------------------------------------------

    def settings(self) -> dict[str, Any]:
        """What a resumed export must share with the one it continues (as JSON values)."""
        out: dict[str, Any] = json.loads(json.dumps({"split": self.split, "worlds": list(self.worlds),
                                                     "shard_size": self.shard_size, "compressed": self.compress,
                                                     **self.meta}))
        return out

    def _clear(self) -> None:
        for old in (*self.dir.glob("shard-*.npz"), *self.dir.glob(".shard-*.tmp.npz")):
            old.unlink()
        (self.dir / "manifest.json").unlink(missing_ok=True)
        (self.dir / PROGRESS).unlink(missing_ok=True)

    def _resume(self) -> bool:
        """Take up the folder's export if it has these settings; False when there is none to take up."""
        done = self.dir / "manifest.json"
        path = done if done.is_file() else self.dir / PROGRESS
        if not path.is_file():
            return False
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise DepthDatasetError(f"{path}: unreadable ({err}); pass --fresh to export the split again") from err
        want = self.settings()
        differ = [k for k in want if record.get(k) != want[k]]
        if differ:
            raise DepthDatasetError(f"{self.dir} holds an export with other settings ({', '.join(differ)}); pass "
                                    "--fresh to replace it, or choose another --out")
        kept: list[dict[str, Any]] = []
        for shard in record.get("shards", []):
            if not (self.dir / shard["file"]).is_file():
                break
            kept.append(shard)
        listed = {s["file"] for s in kept}
        for f in (*self.dir.glob("shard-*.npz"), *self.dir.glob(".shard-*.tmp.npz")):
            if f.name not in listed:
                f.unlink()
        self.shards = kept
        self.count = sum(int(s["count"]) for s in kept)
        self.complete = path == done and len(kept) == len(record.get("shards", []))
        if not self.complete:
            done.unlink(missing_ok=True)
        if kept:
            self.size = (int(record["size"][0]), int(record["size"][1]))
            self._no_surface = not record.get("labelled", False)
            self._extra_keys = tuple(record.get("extras", []))
        self._elapsed0 = float(record.get("elapsed_s", 0.0)) if kept else 0.0
        return True

    def _record(self) -> dict[str, Any]:
        """The manifest's fields so far."""
        extras = list(self._extra_keys or ())
        return {
            "format": FORMAT,
            "version": VERSION if "valid" in extras else 1,
            "count": self.count,
            "size": list(self.size) if self.size else None,
            "rgb": "uint8 (N, H, W, 3) sRGB",
            "depth_mm": "uint16 (N, H, W) planar depth in millimetres; 0 = no return within max_depth_m (inf), or "
                        "where valid is 0 (not seen: neither near nor far); values below min_depth_m*1000 are nearer "
                        "than the sensor minimum",
            "kinds": list(KINDS),
            **self.settings(),
            "labelled": not self._no_surface,
            "extras": extras,
            "shards": self.shards,
            "elapsed_s": round(self._elapsed0 + time.perf_counter() - self._t0, 2),
        }

    # ---- writing ----------------------------------------------------------------------------------

    def add(
        self, rgb: U8, depth_m: npt.ArrayLike, world: int = 0,
        pose: Sequence[float] = (0.0,) * 6, kind: int = 0, aug: AugmentParams = IDENTITY,
        surface: npt.ArrayLike | None = None, extra: Mapping[str, npt.ArrayLike] | None = None,
    ) -> None:
        """One pair: RGB uint8 (H, W, 3) and depth in metres (H, W), ``inf`` = no return (NaN: not seen);
        optionally its (H, W) surface labels and ``extra`` arrays (:data:`EXTRA_DTYPES`), the same for every
        pair of a split."""
        if self.complete:
            raise DepthDatasetError(f"{self.dir}: the split is complete; nothing can be added")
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
        keys = tuple(sorted(extra or {}))
        unknown = set(keys) - set(EXTRA_DTYPES)
        if unknown:
            raise DepthDatasetError(f"unknown per-pair arrays {sorted(unknown)}; known: {', '.join(EXTRA_DTYPES)}")
        if self.count and keys != self._extra_keys:
            raise DepthDatasetError(f"every pair of a split has the same extra arrays; got {list(keys)} after "
                                    f"{list(self._extra_keys or ())}")
        self._no_surface, self._extra_keys = labels is None, keys
        b = self._buf
        b["rgb"].append(rgb)
        b["depth_mm"].append(depth_m_to_mm(d))
        b["world"].append(world)
        b["pose"].append(tuple(pose))
        b["kind"].append(kind)
        b["aug"].append(_aug_row(aug))
        if labels is not None:
            b["surface"].append(labels)
        for k in keys:
            self._extra.setdefault(k, []).append(np.asarray((extra or {})[k], dtype=EXTRA_DTYPES[k]))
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
        for k, rows in self._extra.items():
            arrays[k] = np.stack(rows).astype(EXTRA_DTYPES[k])
        name = f"shard-{len(self.shards):05d}.npz"
        tmp = self.dir / f".{name}.tmp.npz"
        if self.compress:
            np.savez_compressed(tmp, allow_pickle=False, **arrays)
        else:
            np.savez(tmp, allow_pickle=False, **arrays)
        os.replace(tmp, self.dir / name)
        digest = _shard_hash(arrays["rgb"], arrays["depth_mm"])
        self.shards.append({"file": name, "count": len(b["rgb"]), "sha256": digest})
        for v in (*b.values(), *self._extra.values()):
            v.clear()
        _write_json_atomic(self._record(), self.dir / PROGRESS)

    def close(self) -> Path:
        """Write the last shard and the manifest; returns the manifest's path."""
        path = self.dir / "manifest.json"
        if self.complete:
            return path
        self._flush()
        if self.count == 0 or self.size is None:
            raise DepthDatasetError(f"{self.dir}: no pairs were added")
        _write_json_atomic(self._record(), path)
        (self.dir / PROGRESS).unlink(missing_ok=True)
        self.complete = True
        return path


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
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or manifest.get("version") not in VERSIONS:
        raise DepthDatasetError(f"{path}: not a {FORMAT} manifest of version {' or '.join(map(str, VERSIONS))}")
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
    valids: list[U8 | None] = []
    n = 0
    for shard in manifest["shards"]:
        if limit is not None and n >= limit and not spread:
            break
        try:
            with np.load(d / shard["file"]) as z:
                rgb, depth, world = z["rgb"], z["depth_mm"], z["world"]
                surfaces.append(z["surface"] if "surface" in z.files else None)
                valids.append(z["valid"] if "valid" in z.files else None)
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
    masked = [x for x in valids if x is not None]
    valid_all = np.concatenate(masked).astype(bool) if masked and len(masked) == len(valids) else None
    if limit is not None and limit < len(rgb_all):
        keep = spread_indices(len(rgb_all), limit) if spread else slice(0, limit)
        rgb_all, depth_all, world_all = rgb_all[keep], depth_all[keep], world_all[keep]
        surface_all = None if surface_all is None else surface_all[keep]
        valid_all = None if valid_all is None else valid_all[keep]
    return DepthSplit(rgb_all, depth_all, world_all.astype(np.int16), manifest, surface_all, valid_all)


def load_extra(split_dir: str | os.PathLike[str], key: str) -> npt.NDArray[Any]:
    """One per-pair array of every shard of a split (:data:`EXTRA_DTYPES`, e.g. ``intrinsics``), in order."""
    d = Path(split_dir)
    manifest = read_manifest(d)
    if key not in manifest.get("extras", []):
        raise DepthDatasetError(f"{d}: the split has no {key!r} array (it has: {manifest.get('extras', [])})")
    parts = []
    for shard in manifest["shards"]:
        with np.load(d / shard["file"]) as z:
            parts.append(z[key])
    return np.concatenate(parts)
