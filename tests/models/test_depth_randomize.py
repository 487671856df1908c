"""Randomised depth data: draws are deterministic per pair, appearance and camera effects never change the
depth, the field of view stays in its range and is mapped as real images are, and the export resumes."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flight.camera import CameraModel
from models.depth.dataset import (
    SplitWriter,
    load_split,
    read_manifest,
)
from models.depth.errors import DepthDatasetError
from models.depth.export import ExportConfig, SplitSpec, export_dataset
from models.depth.randomize import (
    PROFILES,
    CameraRanges,
    EffectRanges,
    RandomizeConfig,
    draw_intrinsics,
    intrinsic_rays,
    pair_draws,
    pair_rngs,
)
from models.depth.real.camera import Intrinsics

HAS_FFMPEG = shutil.which("ffmpeg") is not None
SMALL = RandomizeConfig(camera=CameraRanges(width=80, height=60),
                        effect_ranges=EffectRanges(h264_p=0.5 if HAS_FFMPEG else 0.0))
WORLDS = ("Depth-05", "Depth-20")


def _cfg(out: Path, rcfg: RandomizeConfig | None = SMALL, worlds: tuple[str, ...] = WORLDS, per_world: int = 3,
         name: str = "train", augment: bool = True, size: int = 32) -> ExportConfig:
    splits = (SplitSpec(name, worlds, per_world, augment),)
    return ExportConfig(out_dir=str(out), size=size, shard_size=2, splits=splits, randomize=rcfg)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rand")
    export_dataset(_cfg(out), progress=False)
    return out


def _world_inputs() -> tuple[object, ...]:
    from sim.scene import compile_primitives, light_array, planes_array
    from sim.surfaces import static_surfaces
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    w = load_world(world_path("Depth-20"))
    prims = compile_primitives(w.boxes, w.cylinders, w.spheres)
    dyn = np.zeros((4, prims.shape[1]))
    return static_surfaces(w), planes_array(w), prims, dyn, light_array(w), w.bounds(), w.ceiling_z


def test_pair_draws_are_deterministic_and_their_parts_independent() -> None:
    inputs = _world_inputs()
    a = pair_draws(pair_rngs(0, "train", 1, 7), RandomizeConfig(), *inputs, True)  # type: ignore[arg-type]
    b = pair_draws(pair_rngs(0, "train", 1, 7), RandomizeConfig(), *inputs, True)  # type: ignore[arg-type]
    other = pair_draws(pair_rngs(0, "train", 1, 8), RandomizeConfig(), *inputs, True)  # type: ignore[arg-type]
    assert a[0] == b[0] and a[2] == b[2] and a[3] == b[3]
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1], strict=True))
    assert a[0] != other[0] and not np.array_equal(a[1].materials, other[1].materials)
    plain = pair_draws(pair_rngs(0, "train", 1, 7), PROFILES["fov"], *inputs, True)  # type: ignore[arg-type]
    assert plain[0] == a[0] and plain[3] == a[3]  # no appearance, no effects: the same camera and flip
    mats = a[1].materials
    assert mats.shape[0] == 2 + len(inputs[0]) + 4  # type: ignore[arg-type]
    assert len(set(mats[:, 0].tolist())) >= 4 and (mats[:, 7] > 0).all()  # several families, every period > 0
    assert 1 <= len(a[1].lights) <= 6


def test_fov_draws_stay_in_range_and_rays_match_the_camera_model() -> None:
    rng = np.random.default_rng(0)
    cfg = CameraRanges()
    fovs = []
    for _ in range(300):
        intr = draw_intrinsics(rng, cfg)
        h, v = intr.fov_deg(cfg.width, cfg.height)
        fovs.append(h)
        assert abs(intr.cx - 159.5) <= 0.02 * 320 + 1e-9 and abs(intr.cy - 119.5) <= 0.02 * 240 + 1e-9
        assert v < h
    assert 50.0 <= min(fovs) < 52.0 and 98.0 < max(fovs) <= 100.0
    cam = CameraModel()
    fx = 160.0 / math.tan(math.radians(45.0))
    assert np.allclose(intrinsic_rays(Intrinsics(fx, fx, 159.5, 119.5), 320, 240), cam.ray_directions())
    with pytest.raises(ValueError, match="hfov_deg"):
        RandomizeConfig(camera=CameraRanges(hfov_deg=(100.0, 50.0)))
    with pytest.raises(ValueError, match="texture family"):
        RandomizeConfig(materials=replace(RandomizeConfig().materials, wall=("velvet",)))


def test_the_worlds_own_look_reproduces_the_renderer() -> None:
    """The shading pass with the world's materials and light gives render_rgbd's image: the pass is faithful."""
    from models.depth.camera_effects import NO_EFFECTS, apply_effects
    from sim.appearance import shade, world_environment, world_materials
    from sim.raycast import hit_buffers, render_depth_hits, render_rgbd
    from sim.simworld import SimulatedWorld
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    with SimulatedWorld(load_world(world_path("Env-6"))) as sw:
        sw.reset_people(np.random.default_rng(0))
        cam = sw.camera.resized(96, 72)
        rays = cam.ray_directions()
        o, r = cam.pose_in_world((0.0, 0.0, 1.2), 0.02, -0.03, 0.7)
        rgb, depth = render_rgbd(sw.grid, sw.crowd.primitives, sw.planes, sw.light, o, r, rays, 10.0)
        hits = hit_buffers(72, 96)
        d2 = render_depth_hits(sw.grid, sw.crowd.primitives, sw.planes, o, r, rays, 10.0, hits)
        lights, env = world_environment(sw.light)
        lin = shade(hits, rays, o, r, sw.grid.prims, sw.crowd.primitives,
                    world_materials(sw.planes, sw.grid.prims, sw.crowd.primitives), lights, env)
    assert np.array_equal(depth, d2)
    assert np.abs(apply_effects(lin, NO_EFFECTS).astype(int) - rgb).max() <= 1


def test_every_texture_family_draws_a_pattern() -> None:
    from sim.appearance import Family, albedo

    u, v = np.meshgrid(np.linspace(0.0, 3.0, 24), np.linspace(0.0, 3.0, 24))
    for fam in Family:
        p0 = 1.0 if fam is Family.WORLD else 0.9  # WORLD: p0 is the world's texture id (checker)
        img = np.array([[albedo(int(fam), 0.6, 0.5, 0.4, 0.1, 0.2, 0.3, p0, 0.3, 0.7, 0.9, 5, a, b)
                         for a, b in zip(ru, rv, strict=True)] for ru, rv in zip(u, v, strict=True)])
        assert np.isfinite(img).all() and (img >= 0).all() and img.max() < 1.5, fam
        assert img.std() > 1e-3, f"{fam.name} is flat"


def test_randomized_export_round_trip(exported: Path) -> None:
    from sim.surfaces import NONE

    m = read_manifest(exported / "train")
    assert m["version"] == 2 and m["count"] == 6 and m["extras"] == ["effects", "intrinsics", "valid"]
    assert m["randomize"]["camera"]["hfov_deg"] == [50.0, 100.0] and m["augment"] is None
    s = load_split(exported / "train", verify=True)
    assert s.valid is not None and s.valid.shape == s.depth_mm.shape and s.surface is not None
    assert (s.depth_mm[~s.valid] == 0).all() and (s.surface[~s.valid] == NONE).all()
    with np.load(exported / "train" / "shard-00000.npz") as z:
        intr, effects = z["intrinsics"], z["effects"]
    assert intr.shape == (2, 6) and ((intr[:, 0] >= 50.0) & (intr[:, 0] <= 100.0)).all()
    narrow = intr[:, 0] < 88.0
    assert (s.valid[:2][narrow].mean(axis=(1, 2)) < 1.0).all()  # a narrower camera leaves a frame unseen
    assert effects.shape == (2, 14) and s.rgb.std() > 5


def test_appearance_and_camera_effects_never_change_the_depth(exported: Path, tmp_path: Path) -> None:
    plain_look = replace(SMALL, appearance=False, effects=False)
    export_dataset(_cfg(tmp_path, plain_look), progress=False)
    a, b = load_split(exported / "train"), load_split(tmp_path / "train")
    assert np.array_equal(a.depth_mm, b.depth_mm) and np.array_equal(a.valid, b.valid)  # type: ignore[arg-type]
    assert np.array_equal(a.surface, b.surface)  # type: ignore[arg-type]
    assert not np.array_equal(a.rgb, b.rgb)
    assert np.abs(a.rgb.astype(float) - b.rgb).mean() > 10


def test_a_fixed_90_degree_camera_gives_the_plain_exports_pairs(tmp_path: Path) -> None:
    """Same split name and seed: the same viewpoints; at the network's own camera the embedding is the
    identity, so depth and labels are the plain export's, bit for bit."""
    fixed = RandomizeConfig(appearance=False, effects=False,
                            camera=CameraRanges(hfov_deg=(90.0, 90.0), principal_jitter=0.0))
    export_dataset(_cfg(tmp_path / "r", fixed, ("Depth-20",), 3, "val", False), progress=False)
    export_dataset(_cfg(tmp_path / "p", None, ("Depth-20",), 3, "val", False), progress=False)
    r, p = load_split(tmp_path / "r" / "val"), load_split(tmp_path / "p" / "val")
    with np.load(tmp_path / "r" / "val" / "shard-00000.npz") as zr, np.load(tmp_path / "p" / "val" /
                                                                           "shard-00000.npz") as zp:
        assert np.array_equal(zr["pose"], zp["pose"])
    assert np.array_equal(r.depth_mm, p.depth_mm) and np.array_equal(r.surface, p.surface)  # type: ignore[arg-type]
    assert r.valid is not None and r.valid.all()
    assert np.abs(r.rgb.astype(int) - p.rgb).max() <= 1


def test_a_narrow_render_is_embedded_as_a_real_image_and_stays_metric() -> None:
    from models.depth.augment import resize_pair
    from models.depth.randomized_views import embed_rgb, embed_truth
    from models.depth.real.mapping import network_pair
    from models.depth.real.source import RealPair
    from sim.raycast import hit_buffers, render_depth_hits, render_rgbd
    from sim.simworld import SimulatedWorld
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    fx = 160.0 / math.tan(math.radians(30.0))  # a 60-degree camera of 320x240
    intr = Intrinsics(fx, fx, 161.0, 118.0)
    with SimulatedWorld(load_world(world_path("Env-6"))) as sw:
        cam = sw.camera
        o, r = cam.pose_in_world((0.5, -0.3, 1.1), 0.0, 0.02, 2.0)
        hits = hit_buffers(240, 320)
        depth60 = render_depth_hits(sw.grid, sw.crowd.primitives, sw.planes, o, r, intrinsic_rays(intr, 320, 240),
                                    10.0, hits)
        rgb90, depth90 = render_rgbd(sw.grid, sw.crowd.primitives, sw.planes, sw.light, o, r, cam.ray_directions(),
                                     10.0)
    native = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    labels = np.ones((240, 320), np.uint8)
    d, lab, valid = embed_truth(depth60, labels, intr, cam, 64, False)
    real = network_pair(RealPair("x", native, np.where(np.isinf(depth60), np.nan, depth60).astype(np.float32),
                                 np.ones((240, 320), bool), intr), cam, 64)
    assert np.array_equal(embed_rgb(native, intr, cam, 64, False), real.rgb)
    assert np.array_equal(np.isnan(d), ~valid) and np.array_equal(valid, ~np.isnan(real.depth_m) | np.isinf(d))
    finite = np.isfinite(d)
    assert np.array_equal(d[finite & real.valid], real.depth_m[finite & real.valid])
    assert 0.25 < valid.mean() < 0.45 and (lab[~valid] == 0).all() and (lab[valid] == 1).all()
    _, d90 = resize_pair(rgb90, depth90, 64, 64)  # the network's own camera, as the plain export renders it
    both = finite & np.isfinite(d90)
    close = np.abs(d[both] - d90[both]) <= 0.02 * d90[both]
    assert close.mean() > 0.9  # the same depth at the same pixel: the scale is the network camera's
    flipped_d, _, flipped_valid = embed_truth(depth60, labels, intr, cam, 64, True)
    assert np.array_equal(flipped_valid, valid[:, ::-1])
    assert np.array_equal(flipped_d, d[:, ::-1], equal_nan=True)


def test_the_export_resumes_to_the_same_bytes(exported: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_add = SplitWriter.add
    calls = {"n": 0}

    def killed_after_three(self: SplitWriter, *args: object, **kw: object) -> None:
        if calls["n"] == 3:
            raise KeyboardInterrupt
        calls["n"] += 1
        real_add(self, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(SplitWriter, "add", killed_after_three)
    with pytest.raises(KeyboardInterrupt):
        export_dataset(_cfg(tmp_path), progress=False)
    split = tmp_path / "train"
    assert (split / "progress.json").is_file() and not (split / "manifest.json").exists()
    assert sorted(f.name for f in split.glob("shard-*.npz")) == ["shard-00000.npz"]  # the third pair was buffered
    monkeypatch.setattr(SplitWriter, "add", real_add)
    export_dataset(_cfg(tmp_path), progress=False)  # resumes at Depth-05's third view (the first two replayed)
    a, b = read_manifest(exported / "train"), read_manifest(split)
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]]
    sa, sb = load_split(exported / "train"), load_split(split)
    for x, y in ((sa.rgb, sb.rgb), (sa.valid, sb.valid), (sa.surface, sb.surface)):
        assert np.array_equal(x, y)  # type: ignore[arg-type]
    with np.load(exported / "train" / "shard-00002.npz") as za, np.load(split / "shard-00002.npz") as zb:
        assert all(np.array_equal(za[k], zb[k]) for k in za.files)
    assert not (split / "progress.json").exists()
    stamp = (split / "manifest.json").stat().st_mtime_ns
    export_dataset(_cfg(tmp_path), progress=False)  # complete: kept as it is
    assert (split / "manifest.json").stat().st_mtime_ns == stamp
    with pytest.raises(DepthDatasetError, match=r"other settings.*per_world.*--fresh"):
        export_dataset(_cfg(tmp_path, per_world=2), progress=False)


def test_the_plain_export_resumes_too(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = _cfg(tmp_path / "full", None, ("Depth-05",), 3)
    export_dataset(cfg, progress=False)
    real_add = SplitWriter.add

    def killed(self: SplitWriter, *args: object, **kw: object) -> None:
        if self.count == 2:
            raise KeyboardInterrupt
        real_add(self, *args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(SplitWriter, "add", killed)
    with pytest.raises(KeyboardInterrupt):
        export_dataset(replace(cfg, out_dir=str(tmp_path / "again")), progress=False)
    monkeypatch.setattr(SplitWriter, "add", real_add)
    export_dataset(replace(cfg, out_dir=str(tmp_path / "again")), progress=False)
    a, b = read_manifest(tmp_path / "full" / "train"), read_manifest(tmp_path / "again" / "train")
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]] and b["version"] == 1
    export_dataset(replace(cfg, out_dir=str(tmp_path / "again"), size=24), progress=False, fresh=True)
    assert read_manifest(tmp_path / "again" / "train")["size"] == [24, 24]


def test_training_takes_a_randomised_split_and_masks_the_unseen_frame(exported: Path, tmp_path: Path) -> None:
    import torch

    from models.depth.networks import DiscriminatorConfig, GeneratorConfig
    from models.depth.train import TrainConfig, batch_valid, train

    split = load_split(exported / "train")
    seen = batch_valid(split, np.array([0, 1]))
    assert seen is not None and seen.shape == (2, 1, 32, 32) and torch.equal(seen[:, 0].bool(),
                                                                             torch.from_numpy(split.valid[:2]))
    cfg = TrainConfig(data_dir=str(exported), run_dir=str(tmp_path / "run"), train_split="train", val_split="train",
                      max_steps=2, budget_s=60.0, checkpoint_every_s=60.0, batch_size=2, val_limit=4)
    res = train(cfg, GeneratorConfig(input_size=32, base_filters=8), DiscriminatorConfig(base_filters=4),
                progress=False)
    assert res.step == 2 and math.isfinite(res.val["l1"])


def test_the_command_lines_profiles_are_the_configs() -> None:
    from models.depth.cli import RANDOMIZE_PROFILES

    assert tuple(PROFILES) == RANDOMIZE_PROFILES
