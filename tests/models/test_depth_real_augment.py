"""Augmented real pairs (`uav-oa train depth --finetune --real ... --real-augment N`): seen nearer or farther by
the canonical-camera transform, so how large a thing looks in the network's camera still tells its metres;
drawn from the run's seed alone; the checkpoints still score the pairs as recorded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from real_rgbd import INTR, write_tum

from flight.camera import CameraModel
from models.depth.augment import IDENTITY
from models.depth.camera_effects import NO_EFFECTS
from models.depth.randomize import EffectRanges
from models.depth.real.augment import RealAugmentConfig, RealAugmentDraw, apply, augmented, draw
from models.depth.real.camera import Intrinsics
from models.depth.real.mapping import network_pair
from models.depth.real.source import RealPair
from models.depth.real.training_pairs import real_parts
from models.depth.train import TrainConfig, _train_command
from uav_oa.cli import main

W, H, F = 320, 240, 300.0


def _square_pair(side_px: int, depth_m: float) -> RealPair:
    """A white square of ``side_px`` on grey at the image's centre, a wall at ``depth_m`` everywhere."""
    rgb = np.full((H, W, 3), 60, np.uint8)
    y0, x0 = (H - side_px) // 2, (W - side_px) // 2
    rgb[y0:y0 + side_px, x0:x0 + side_px] = 255
    depth = np.full((H, W), depth_m, np.float32)
    return RealPair("square", rgb, depth, np.ones((H, W), bool), Intrinsics(F, F, (W - 1) / 2, (H - 1) / 2))


def _width_in_network(pair: RealPair) -> tuple[float, float]:
    """The square's width in the network's 128 px input and the depth on it."""
    net = network_pair(pair, CameraModel(), 128)
    row = net.rgb[64, :, 0].astype(float)
    return float((row > 157).sum()), float(np.nanmedian(net.depth_m[60:68, 60:68]))


@pytest.mark.parametrize("zoom", [0.8, 1.25])
def test_a_zoomed_pair_keeps_size_times_distance(zoom: float) -> None:
    """The square's real size is width x depth / focal: the augmented pair shows the same size."""
    pair = _square_pair(60, 3.0)
    d = RealAugmentDraw(zoom, 0.0, 0.0, IDENTITY)
    w0, z0 = _width_in_network(pair)
    w1, z1 = _width_in_network(apply(pair, d))
    assert z1 == pytest.approx(z0 / zoom, rel=1e-5)
    assert w1 == pytest.approx(w0 * zoom, abs=1.5)  # looks zoom x larger ...
    assert w1 * z1 == pytest.approx(w0 * z0, rel=0.08)  # ... at 1 / zoom of the depth: the same real size


def test_apply_moves_the_principal_point_keeps_the_mask_and_changes_only_colour() -> None:
    pair = _square_pair(40, 2.0)
    valid = pair.valid.copy()
    valid[:5] = False
    pair = RealPair(pair.name, pair.rgb, np.where(valid, pair.depth_m, np.nan).astype(np.float32), valid,
                    pair.intrinsics)
    rng = np.random.default_rng(3)
    d = draw(rng, W, H, RealAugmentConfig())
    out = apply(pair, d)
    k, k2 = pair.intrinsics, out.intrinsics
    assert k2.fx == pytest.approx(k.fx / d.zoom) and k2.fy == pytest.approx(k.fy / d.zoom)
    assert abs(k2.cx - k.cx) <= 0.08 * W and abs(k2.cy - k.cy) <= 0.08 * H
    assert np.array_equal(out.valid, valid) and np.isnan(out.depth_m[~valid]).all()
    assert out.rgb.shape == pair.rgb.shape and not np.array_equal(out.rgb, pair.rgb)
    assert pair.depth_m[10, 10] == 2.0  # the input is not touched


def test_draws_stay_in_their_ranges() -> None:
    cfg = RealAugmentConfig(zoom=(0.8, 1.25), shift=0.05)
    rng = np.random.default_rng(0)
    draws = [draw(rng, W, H, cfg) for _ in range(400)]
    zooms = np.array([d.zoom for d in draws])
    assert zooms.min() >= 0.8 and zooms.max() <= 1.25 and (zooms < 1).any() and (zooms > 1).any()
    assert np.mean(np.log(zooms)) == pytest.approx(0.0, abs=0.02)  # log-uniform about 1
    assert max(abs(d.dx_px) for d in draws) <= 0.05 * W and max(abs(d.dy_px) for d in draws) <= 0.05 * H
    with pytest.raises(ValueError, match="zoom must be"):
        RealAugmentConfig(zoom=(1.2, 1.1))


def test_augmented_copies_follow_from_the_rng_alone() -> None:
    pair = _square_pair(40, 2.0)
    a = augmented(pair, 3, np.random.default_rng([0, 0, 1]))
    b = augmented(pair, 3, np.random.default_rng([0, 0, 1]))
    c = augmented(pair, 3, np.random.default_rng([1, 0, 1]))
    assert len(a) == 3
    assert all(np.array_equal(x.rgb, y.rgb) and x.intrinsics == y.intrinsics for x, y in zip(a, b, strict=True))
    assert any(x.intrinsics != y.intrinsics for x, y in zip(a, c, strict=True))


def test_real_parts_add_the_copies_and_score_the_pairs_as_recorded(tmp_path: Path) -> None:
    office = f"tum:{write_tum(tmp_path / 'office', n=4)},{INTR}"
    plain, plain_fit = real_parts([office], "time:0.5", 32)
    aug, fit = real_parts([office], "time:0.5", 32, augment=2, seed=7)
    again, _ = real_parts([office], "time:0.5", 32, augment=2, seed=7)
    other, _ = real_parts([office], "time:0.5", 32, augment=2, seed=8)
    assert len(plain.rgb) == 4 and len(aug.rgb) == 2 * 2 * (1 + 2)  # 2 pairs, each with 2 copies, all mirrored
    assert np.array_equal(fit.rgb, plain_fit.rgb) and np.array_equal(fit.depth_mm, plain_fit.depth_mm)
    assert np.array_equal(aug.rgb, again.rgb) and not np.array_equal(aug.rgb, other.rgb)
    assert np.array_equal(aug.rgb[3], aug.rgb[2][:, ::-1])  # a copy and its mirror image
    # pair 0 is 1 m everywhere: its copies are at 1 / zoom, within the zoom range
    centre = aug.depth_mm[2:6:2, 16, 16] / 1000.0
    assert ((centre >= 1 / 1.25 - 1e-3) & (centre <= 1 / 0.8 + 1e-3)).all() and not np.allclose(centre, 1.0)
    assert (aug.depth_mm[~aug.valid] == 0).all()


def test_real_augment_needs_real_pairs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="real_augment copies real pairs"):
        TrainConfig(real_augment=4)
    assert main(["train", "depth", "--real-augment", "4", "--run-dir", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--real-augment copies real pairs" in err[0]


def test_the_recorded_command_repeats_the_augmentation_and_the_mix() -> None:
    tc = {"data_dir": "d", "run_dir": "r", "budget_s": 600, "seed": 3, "threads": 1, "batch_size": 8,
          "finetune_from": "g.pt", "real": ["tum:o"], "real_split": "order:0.5", "real_augment": 16,
          "mix_sim": 0.5, "mix_limit": 4000}
    cmd = _train_command(tc)
    assert "--real tum:o --split order:0.5 --real-augment 16 --mix-sim 0.5 --mix-limit 4000" in cmd
    assert "--real-augment" not in _train_command({**tc, "real_augment": 0, "mix_sim": 0.0})


def test_another_camera_is_drawn_after_the_rest_and_changes_only_the_image() -> None:
    """Without ``camera`` a seed draws what it drew before; with it, the same zoom, move and colours and then
    another camera's effects (never H.264, which needs a batch of frames)."""
    plain = [draw(np.random.default_rng(s), W, H, RealAugmentConfig()) for s in range(20)]
    cam = [draw(np.random.default_rng(s), W, H, RealAugmentConfig(camera=EffectRanges(h264_p=1.0)))
           for s in range(20)]
    assert all(p.effects == NO_EFFECTS for p in plain)
    for p, c in zip(plain, cam, strict=True):
        assert (c.zoom, c.dx_px, c.dy_px, c.colour) == (p.zoom, p.dx_px, p.dy_px, p.colour)
        assert c.effects != NO_EFFECTS and c.effects.h264_qp == 0
    pair = _square_pair(60, 3.0)
    a, b = apply(pair, plain[0]), apply(pair, cam[0])
    assert np.array_equal(a.depth_m, b.depth_m) and np.array_equal(a.valid, b.valid)
    assert a.intrinsics == b.intrinsics
    assert np.abs(a.rgb.astype(int) - b.rgb.astype(int)).mean() > 1.0


def test_real_parts_take_the_zoom_range_and_the_camera(tmp_path: Path) -> None:
    office = f"tum:{write_tum(tmp_path / 'office', n=4)},{INTR}"
    base, _ = real_parts([office], "time:0.5", 32, augment=2, seed=7)
    cam, _ = real_parts([office], "time:0.5", 32, augment=2, seed=7,
                        augment_cfg=RealAugmentConfig(camera=EffectRanges()))
    wide, _ = real_parts([office], "time:0.5", 32, augment=2, seed=7,
                         augment_cfg=RealAugmentConfig(zoom=(2.0, 2.0)))
    assert np.array_equal(base.depth_mm, cam.depth_mm) and not np.array_equal(base.rgb, cam.rgb)
    assert np.array_equal(base.rgb[:2], cam.rgb[:2])  # the recorded pair and its mirror image are left alone
    centre = wide.depth_mm[2:6:2, 16, 16] / 1000.0  # pair 0 is 1 m everywhere
    assert np.allclose(centre, 0.5, atol=2e-3)


def test_zoom_and_camera_need_copies_and_a_valid_range(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="give real_augment > 0"):
        TrainConfig(real=("tum:o",), finetune_from="g.pt", real_augment_camera=True)
    office = f"tum:{write_tum(tmp_path / 'office', n=4)},{INTR}"
    base = ["train", "depth", "--finetune", "--real", office, "--run-dir", str(tmp_path / "x")]
    for extra, says in ((["--real-augment-camera"], "they need --real-augment N"),
                        (["--real-augment", "2", "--real-augment-zoom", "1.5", "1.2"], "0 < LO <= HI, got 1.5 1.2")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "x").exists()


def test_the_recorded_command_repeats_the_zoom_and_the_camera() -> None:
    tc = {"data_dir": "d", "run_dir": "r", "budget_s": 600, "seed": 3, "threads": 1, "batch_size": 8,
          "finetune_from": "g.pt", "real": ["tum:o"], "real_split": "order:0.5", "real_augment": 16,
          "real_augment_zoom": [0.6, 1.6], "real_augment_camera": True}
    assert "--real-augment 16 --real-augment-zoom 0.6 1.6 --real-augment-camera" in _train_command(tc)
    plain = _train_command({**tc, "real_augment_zoom": [0.8, 1.25], "real_augment_camera": False})
    assert "--real-augment-zoom" not in plain and "--real-augment-camera" not in plain


def test_a_window_is_drawn_after_the_rest_and_stays_in_its_range() -> None:
    cfg = RealAugmentConfig(crop=0.5)
    plain = [draw(np.random.default_rng(s), W, H, RealAugmentConfig()) for s in range(200)]
    cropped = [draw(np.random.default_rng(s), W, H, cfg) for s in range(200)]
    assert all(p.window is None for p in plain)
    for p, c in zip(plain, cropped, strict=True):
        assert (c.zoom, c.dx_px, c.dy_px, c.colour) == (p.zoom, p.dx_px, p.dy_px, p.colour)
        assert c.window is not None
        x0, y0, cw, ch = c.window
        assert 0.5 * W - 1 <= cw <= W and 0.5 * H - 1 <= ch <= H and cw / W == pytest.approx(ch / H, abs=0.01)
        assert 0 <= x0 <= W - cw and 0 <= y0 <= H - ch
    sizes = np.array([c.window[2] for c in cropped if c.window is not None])
    assert sizes.min() < 0.6 * W and sizes.max() > 0.9 * W
    for bad in (0.05, 1.5):
        with pytest.raises(ValueError, match="crop must be in"):
            RealAugmentConfig(crop=bad)


def test_a_window_is_seen_where_its_rays_fall() -> None:
    """The kept window lands in the network's frame where it lay in the whole view, at the same size and depth;
    the rest of the frame is not seen (its depth masked)."""
    pair = _square_pair(40, 2.0)
    whole = network_pair(pair, CameraModel(), 128)
    x0, y0, cw, ch = 100, 60, 160, 120  # the square (140-179 x 100-139) lies inside
    part = network_pair(apply(pair, RealAugmentDraw(1.0, 0.0, 0.0, IDENTITY, window=(x0, y0, cw, ch))),
                        CameraModel(), 128)
    square = whole.rgb[..., 0] > 157
    assert square.sum() > 20 and np.array_equal(part.rgb[..., 0] > 157, square)
    assert 0 < part.valid.sum() < whole.valid.sum() / 3  # a window of a quarter of the view
    assert np.allclose(part.depth_m[part.valid], 2.0)
    assert part.valid[np.nonzero(square)].all()


def test_the_crop_needs_copies_and_is_recorded(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    office = f"tum:{write_tum(tmp_path / 'office', n=4)},{INTR}"
    base = ["train", "depth", "--finetune", "--real", office, "--run-dir", str(tmp_path / "x")]
    for extra, says in ((["--real-augment-crop", "0.5"], "they need --real-augment N"),
                        (["--real-augment", "2", "--real-augment-crop", "0"], "in [0.1, 1], got 0")):
        assert main([*base, *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "x").exists()
    tc = {"data_dir": "d", "run_dir": "r", "budget_s": 600, "seed": 3, "threads": 1, "batch_size": 8,
          "finetune_from": "g.pt", "real": ["tum:o"], "real_split": "order:0.5", "real_augment": 16}
    assert "--real-augment 16 --real-augment-crop 0.5" in _train_command({**tc, "real_augment_crop": 0.5})
    assert "--real-augment-crop" not in _train_command(tc)
    assert TrainConfig(real=("tum:o",), finetune_from="g.pt", real_augment=2,
                       real_augment_crop=0.5).augment_config().crop == 0.5
