"""`uav-oa depth evaluate --real`: the scoring protocol (masks, median scaling, the constant baseline, pixel
weighting), the JSON keys, the sample PNG, and one `uav-oa: error:` line for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from real_rgbd import INTR, write_pairs, write_tum

from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.real.protocol import RealScores, predictions, scored_mask
from models.depth.real.report import Sample, colour_scale_m, sample_grid
from uav_oa.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    return save_atomic(generator_checkpoint(gen, {"seed": 0}, half=True), tmp_path_factory.mktemp("ckpt") / "g.pt")


# ---- the protocol (pure) ----------------------------------------------------------------------


def test_scored_pixels_exclude_masked_out_of_range_and_unseen() -> None:
    true = np.array([[1.0, 0.2, 11.0, np.nan, 2.0, 3.0]])
    valid = np.array([[True, True, True, False, False, True]])
    pred = np.array([[1.0, 1.0, 1.0, 1.0, 1.0, np.nan]])
    assert scored_mask(pred, true, valid).tolist() == [[True, False, False, False, False, False]]


def test_median_scaling_and_the_constant_baseline() -> None:
    true = np.array([0.5, 1.0, 2.0, 4.0])
    mask = np.ones(4, bool)
    p = predictions(2.0 * true, true, mask)
    assert np.allclose(p["median_scaled"], true)  # a prediction right up to scale is perfect after scaling
    assert np.allclose(p["constant"], 1.5)  # the true median on the scored pixels
    scores = RealScores()
    scores.add(2.0 * true[None], true[None], mask[None])
    r = scores.result()
    assert r["median_scaled"] == {"abs_rel": pytest.approx(0.0), "rmse": pytest.approx(0.0), "delta1": 1.0}
    assert r["raw"]["delta1"] == 0.0 and r["raw"]["abs_rel"] == pytest.approx(1.0)
    assert r["constant"]["delta1"] == 0.0  # 1.5 against 0.5, 1, 2, 4: every ratio >= 1.33
    assert scores.pairs == 1 and scores.pixels == 4


def test_scores_are_pixel_weighted_over_the_same_pixels() -> None:
    """A big image counts in proportion to its scored pixels, and the constant uses the same pixels."""
    scores = RealScores()
    big_true = np.full((10, 10), 2.0)
    scores.add(np.full((10, 10), 2.0), big_true, np.ones((10, 10), bool))  # 100 pixels, all hits
    small_true = np.array([[1.0, 1.0, 5.0]])
    small_pred = np.array([[5.0, 5.0, 5.0]])
    scores.add(small_pred, small_true, np.array([[True, True, False]]))  # 2 scored pixels, both misses
    r = scores.result()
    assert r["raw"]["delta1"] == pytest.approx(100 / 102)  # not the image mean (0.5)
    assert r["constant"]["delta1"] == pytest.approx(1.0)  # the masked 5 m pixel never enters the median
    assert r["median_scaled"]["delta1"] == pytest.approx(1.0)


def test_an_image_without_scored_pixels_counts_as_a_pair_only() -> None:
    scores = RealScores()
    scores.add(np.ones((2, 2)), np.full((2, 2), 20.0), np.ones((2, 2), bool))
    assert scores.pairs == 1 and scores.pixels == 0
    assert scores.result()["raw"] == {"abs_rel": None, "rmse": None, "delta1": None}


def test_sample_grid_rows_share_the_truths_scale() -> None:
    true = np.full((48, 64), 2.0, np.float32)
    true[0, 0] = np.nan
    assert colour_scale_m(true) == 2.0 and colour_scale_m(np.full((2, 2), 0.4)) == 1.0
    rgb = np.zeros((48, 64, 3), np.uint8)
    grid = sample_grid([Sample("a", rgb, true.copy(), true), Sample("b", rgb, 0.5 * true, true)])
    assert grid.shape == (480, 3 * 320, 3) and grid.dtype == np.uint8
    assert np.array_equal(grid[200, 320 + 160], grid[200, 640 + 160])  # equal depth, equal colour
    assert not np.array_equal(grid[440, 320 + 160], grid[440, 640 + 160])


# ---- the command ------------------------------------------------------------------------------


def test_evaluate_real_end_to_end(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tum = write_tum(tmp_path / "office", n=3)
    pairs = write_pairs(tmp_path / "mine", ("a", "b"))
    out = tmp_path / "out"
    args = ["depth", "evaluate", "--real", f"tum:{tum},{INTR}", f"{pairs},{INTR},name=bench", "--checkpoint", str(ckpt),
            "--out", str(out), "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    metric_keys = {"abs_rel", "rmse", "delta1"}
    assert set(result) == {"sources", "all", "pairs"} and result["pairs"] == 5
    assert list(result["sources"]) == ["office", "bench"]
    for group in [*result["sources"].values(), result["all"]]:
        assert set(group) == {"raw", "median_scaled", "constant"}
        assert all(set(m) == metric_keys and all(isinstance(v, float) for v in m.values()) for m in group.values())
    # every image is one depth (1 + k m): the constant is exact there; median scaling is too for a flat prediction
    assert result["all"]["constant"]["delta1"] == 1.0
    assert "| office | 3 | raw |" in captured.err and "| all | 5 |" in captured.err
    assert json.loads((out / "real_report.json").read_text()) == result
    png = cv2.imread(str(out / "real_samples.png"))
    assert png is not None and png.shape[0] == 4 * 240  # two samples per source
    assert main([*args[:-1], "--real-view", "squash", "--real-fill", "black"]) == 0


def test_evaluate_real_needs_no_simulated_data(ckpt: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # no runs/depth-data here; the default --out is made under it
    assert main(["depth", "evaluate", "--real", f"{write_pairs(tmp_path / 'p')},{INTR}",
                 "--checkpoint", str(ckpt)]) == 0
    assert "| p | 2 | raw |" in capsys.readouterr().out
    assert (tmp_path / "runs/depth/real-eval/real_report.json").is_file()
    assert main(["depth", "evaluate", "--data", str(tmp_path / "none")]) == 2  # the simulated evaluation as before
    assert "runs/depth/best.pt does not exist" in capsys.readouterr().err


def test_bad_folders_are_one_error_line(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    no_list = write_tum(tmp_path / "bad", 2)
    (no_list / "associations.txt").unlink()
    for source, message in ((f"{empty},{INTR}", "empty: cannot tell the kind of source"),
                            (f"tum:{no_list},{INTR}", "bad: no associations.txt, nor rgb.txt and depth.txt")):
        assert main(["depth", "evaluate", "--real", source, "--checkpoint", str(ckpt)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("uav-oa: error: ") and message in err[0]


def test_bad_images_are_one_error_line(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = write_pairs(tmp_path / "p", ("a",))
    assert cv2.imwrite(str(root / "a.depth.png"), np.zeros((48, 64, 3), np.uint8))
    assert main(["depth", "evaluate", "--real", f"pairs:{root},{INTR}", "--checkpoint", str(ckpt)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("uav-oa: error: ") and "a.depth.png: depth image must be 16-bit single-channel" in err[-1]
    assert len([line for line in err if line.startswith("uav-oa: error")]) == 1


# ---- the ceiling: the truth through the mapping ----------------------------------------------------------


def _scored_truth(depth: np.ndarray, size: int) -> dict[str, dict[str, float | None]]:
    from flight.camera import CameraModel
    from models.depth.real.camera import Intrinsics
    from models.depth.real.mapping import truth_through_mapping
    from models.depth.real.source import RealPair

    h, w = depth.shape
    valid = np.isfinite(depth)
    pair = RealPair("p", np.zeros((h, w, 3), np.uint8), depth.astype(np.float32), valid,
                    Intrinsics(615.0, 615.0, (w - 1) / 2, (h - 1) / 2))  # a RealSense: 55 deg
    scores = RealScores()
    scores.add(truth_through_mapping(pair, CameraModel(), size), pair.depth_m, valid)
    return scores.result()


def test_the_truth_through_the_mapping_keeps_what_the_input_resolves_and_loses_what_it_does_not() -> None:
    plane = np.full((480, 640), 2.0)
    plane[100:140, 200:260] = np.nan  # a sensor hole: filled from its neighbours, never scored
    assert _scored_truth(plane, 128)["raw"] == {"abs_rel": pytest.approx(0.0, abs=1e-6),
                                                "rmse": pytest.approx(0.0, abs=1e-5), "delta1": 1.0}
    yy, xx = np.mgrid[0:480, 0:640]
    blocks = np.where(((yy // 120) + (xx // 160)) % 2 == 0, 1.0, 4.0)  # a 4 x 4 board: resolved at 128 px
    fine = np.where(((yy // 2) + (xx // 2)) % 2 == 0, 1.0, 4.0)  # 2-pixel squares: the 66 x 67 px it gets lose them
    coarse, lost = _scored_truth(blocks, 128)["raw"]["delta1"], _scored_truth(fine, 128)["raw"]["delta1"]
    assert coarse is not None and lost is not None
    assert coarse > 0.85 and lost < 0.7, (coarse, lost)  # the board loses its edges alone
    finer = _scored_truth(blocks, 512)["raw"]["delta1"]
    assert finer is not None and finer > coarse + 0.03, (finer, coarse)  # a larger input resolves more


def test_truth_view_scores_no_network(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = write_pairs(tmp_path / "p")
    assert main(["depth", "evaluate", "--real", f"pairs:{root},{INTR}", "--checkpoint", str(ckpt),
                 "--real-view", "truth", "--json", "--out", str(tmp_path / "out")]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out.strip().splitlines()[-1])
    assert result["all"]["raw"]["delta1"] > 0.9 and result["pairs"] == 2
    assert "no network: the true depth itself" in captured.err and "(its input size only)" in captured.err
