"""Depth data: export round trip and determinism, depth encoding, augmentation geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from models.depth.augment import IDENTITY, AugmentConfig, AugmentParams, augment_pair, draw_params, photometric
from models.depth.dataset import (
    SplitWriter,
    depth_m_to_mm,
    depth_mm_to_m,
    load_split,
    read_manifest,
    spread_indices,
)
from models.depth.errors import DepthDatasetError
from models.depth.export import ExportConfig, SplitSpec, export_dataset


def _tiny(out: Path, seed: int = 0) -> ExportConfig:
    splits = (SplitSpec("aug", ("Depth-05", "Depth-20"), 4, True), SplitSpec("plain", ("Env-6",), 3, False))
    return ExportConfig(out_dir=str(out), seed=seed, size=32, shard_size=5, splits=splits)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("depth-data")
    export_dataset(_tiny(out), progress=False)
    return out


def test_export_round_trip(exported: Path) -> None:
    m = read_manifest(exported / "aug")
    assert m["format"] == "uav-oa-depth-rgbd" and m["count"] == 8 and m["size"] == [32, 32]
    assert m["worlds"] == ["Depth-05", "Depth-20"] and m["augmented"] is True
    assert [s["count"] for s in m["shards"]] == [5, 3]
    s = load_split(exported / "aug", verify=True)
    assert s.rgb.shape == (8, 32, 32, 3) and s.rgb.dtype == np.uint8
    assert s.depth_mm.shape == (8, 32, 32) and s.depth_mm.dtype == np.uint16
    assert list(s.world) == [0, 0, 0, 0, 1, 1, 1, 1]
    assert int(s.depth_mm.max()) <= 10_000 and s.rgb.std() > 5  # real images, depth within the sensor's range
    with np.load(exported / "aug" / "shard-00000.npz") as z:
        pose, kind = z["pose"], z["kind"]
    assert pose.shape == (5, 6) and np.all((pose[:, 2] >= 0.9) & (pose[:, 2] <= 1.5))
    assert np.all(np.abs(pose[:, 3:5]) <= np.radians(6.0) + 1e-6) and set(kind.tolist()) <= {0, 1, 2}
    plain = read_manifest(exported / "plain")
    assert plain["augmented"] is False and plain["augment"] is None and plain["worlds"] == ["Env-6"]


def test_spread_subset_covers_every_world(exported: Path) -> None:
    """A spread limit samples the whole split (both worlds); a plain limit keeps the first pairs."""
    full = load_split(exported / "aug")
    first = load_split(exported / "aug", limit=3)
    spread = load_split(exported / "aug", limit=3, spread=True)
    assert list(first.world) == [0, 0, 0] and list(spread.world) == [0, 1, 1]
    assert np.array_equal(spread.rgb, full.rgb[[0, 4, 7]]) and np.array_equal(spread.depth_mm, full.depth_mm[[0, 4, 7]])
    assert len(load_split(exported / "aug", limit=50, spread=True).rgb) == 8
    assert list(spread_indices(10, 4)) == [0, 3, 6, 9] and list(spread_indices(5, 5)) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="count <= total"):
        spread_indices(3, 4)


def test_viewpoints_keep_clearance(exported: Path) -> None:
    from sim.simworld import SimulatedWorld
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    with np.load(exported / "aug" / "shard-00000.npz") as z:
        poses = z["pose"][:4]  # Depth-05's views
    with SimulatedWorld(load_world(world_path("Depth-05"))) as sw:
        for p in poses:  # no people in Depth-05: static clearance is the clearance
            assert sw.distance_to_obstacle(p[:3].astype(float)) >= 0.35 - 1e-4


def test_export_is_deterministic(exported: Path, tmp_path: Path) -> None:
    export_dataset(_tiny(tmp_path), progress=False, only=["aug"])
    a, b = read_manifest(exported / "aug"), read_manifest(tmp_path / "aug")
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]]
    assert np.array_equal(load_split(exported / "aug").rgb, load_split(tmp_path / "aug").rgb)
    export_dataset(_tiny(tmp_path / "other", seed=1), progress=False, only=["aug"])
    c = read_manifest(tmp_path / "other" / "aug")
    assert c["shards"][0]["sha256"] != a["shards"][0]["sha256"]


def test_depth_encoding_round_trip() -> None:
    d = np.array([0.25, 0.3, 1.2341, 10.0, np.inf, np.nan], dtype=np.float32)
    mm = depth_m_to_mm(d)
    assert mm.dtype == np.uint16 and mm.tolist() == [250, 300, 1234, 10000, 0, 0]
    back = depth_mm_to_m(mm)
    assert back.dtype == np.float32 and np.isinf(back[4:]).all()
    assert np.allclose(back[:4], [0.25, 0.3, 1.234, 10.0])


def test_geometric_augmentation_moves_rgb_and_depth_together() -> None:
    h, w = 24, 32  # a native frame where colour encodes depth, column by column
    depth = np.tile(np.linspace(0.5, 9.0, w, dtype=np.float32), (h, 1))
    rgb = np.repeat((depth / 10.0 * 255).astype(np.uint8)[..., None], 3, axis=2)
    p = AugmentParams(True, 1.15, 0.7, 0.3, 1.0, 1.0, 1.0, 1.0, (0, 1, 2, 3))
    r, d = augment_pair(rgb, depth, 16, p)
    assert r.shape == (16, 16, 3) and d.shape == (16, 16)
    assert np.all(np.diff(d[0]) <= 0)  # flipped: depth now decreases left to right
    assert np.abs(r[..., 0].astype(float) - d / 10.0 * 255).max() < 12  # still registered
    _, d0 = augment_pair(rgb, depth, 16, IDENTITY)
    assert np.all(np.diff(d0[0]) >= 0) and d0[0, 0] < d[0, 0]


def test_photometric_ranges_and_identity() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (8, 8, 3), dtype=np.uint8)
    assert np.array_equal(photometric(img, IDENTITY), img)
    dark = AugmentParams(False, 1.0, 0, 0, 0.5, 1.0, 1.0, 1.0, (0, 1, 2, 3))
    assert photometric(img, dark).mean() < img.mean() * 0.6
    grey = AugmentParams(False, 1.0, 0, 0, 1.0, 1.0, 0.0, 1.0, (0, 1, 2, 3))
    g = photometric(img, grey).astype(int)
    assert np.abs(g[..., 0] - g[..., 1]).max() <= 1
    p = draw_params(np.random.default_rng(1), AugmentConfig())
    assert 0.7 <= p.brightness <= 1.3 and 1.0 <= p.scale <= 1.15 and sorted(p.order) == [0, 1, 2, 3]


def test_split_writer_and_clear_errors(tmp_path: Path) -> None:
    with SplitWriter(tmp_path / "s", "mine", worlds=("office",), note="hand-made") as w:
        w.add(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 2.0))
    m = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert m["count"] == 1 and m["note"] == "hand-made"
    with pytest.raises(DepthDatasetError, match=r"depth \(H, W\)"):
        SplitWriter(tmp_path / "t", "t", ("x",)).add(np.zeros((8, 8, 3), np.uint8), np.zeros((4, 4)))
    with pytest.raises(DepthDatasetError, match=r"manifest\.json"):
        load_split(tmp_path / "nothing")
    (tmp_path / "s" / "shard-00000.npz").unlink()
    with pytest.raises(DepthDatasetError, match="missing"):
        load_split(tmp_path / "s")


def test_exported_views_carry_their_surface_labels(exported: Path) -> None:
    """Every pixel's label (sim.surfaces) rides along with its depth, through the augmentation's crop and flip."""
    from sim.surfaces import FLOOR, NONE, SURFACES, WALL

    full = load_split(exported / "aug")
    assert full.surface is not None and full.surface.shape == full.depth_mm.shape and full.surface.dtype == np.uint8
    assert int(full.surface.max()) < len(SURFACES)
    valid = full.depth_mm >= 300
    assert np.all(full.surface[valid] != NONE)  # a return within range hit something
    assert (full.surface == FLOOR).any() and (full.surface == WALL).any()
    spread = load_split(exported / "aug", limit=3, spread=True)
    assert spread.surface is not None and np.array_equal(spread.surface, full.surface[[0, 4, 7]])


def test_splits_without_labels_still_load(tmp_path: Path) -> None:
    with SplitWriter(tmp_path / "s", "mine", worlds=("office",)) as w:
        w.add(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 2.0))
    assert load_split(tmp_path / "s").surface is None
    w = SplitWriter(tmp_path / "t", "t", ("x",))
    w.add(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 2.0), surface=np.ones((8, 8), np.uint8))
    with pytest.raises(DepthDatasetError, match="every pair of a split or for none"):
        w.add(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 2.0))
    with pytest.raises(DepthDatasetError, match="uint8"):
        w.add(np.zeros((8, 8, 3), np.uint8), np.full((8, 8), 2.0), surface=np.ones((8, 8)))


def test_labels_follow_the_depth_through_zoom_crop_and_flip() -> None:
    from models.depth.augment import geometric, geometric_labels

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (24, 32, 3), dtype=np.uint8)
    labels = rng.integers(0, 6, (24, 32)).astype(np.uint8)
    for p in (IDENTITY, AugmentParams(True, 1.25, 0.3, 0.8, 1.0, 1.0, 1.0, 1.0, (0, 1, 2, 3))):
        _, as_depth = geometric(rgb, labels.astype(np.float32), 16, p)  # depth is resized nearest-neighbour too
        assert np.array_equal(geometric_labels(labels, 16, p), as_depth.astype(np.uint8))
