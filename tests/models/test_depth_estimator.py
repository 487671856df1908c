"""DepthEstimator and `depth predict`: safe checkpoint loading, clear errors, PNG outputs."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from flight.camera import CameraModel
from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.errors import DepthCheckpointError, DepthInputError
from models.depth.estimator import DepthEstimator
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.predict import predict_images
from uav_oa.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    path = tmp_path_factory.mktemp("ckpt") / "g.pt"
    return save_atomic(generator_checkpoint(gen, {"seed": 0}, half=True), path)


def test_predict_at_the_camera_size(ckpt: Path) -> None:
    est = DepthEstimator.load(ckpt)
    assert est.input_size == 32 and not est.generator.training
    frame = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    depth = est.predict(frame)
    assert depth.shape == (240, 320) and depth.dtype == np.float32
    assert float(depth.min()) >= 0.3 - 1e-5 and float(depth.max()) <= 10.0 + 1e-4
    assert est.predict(frame, size=(84, 84)).shape == (84, 84)
    assert np.array_equal(est.predict(frame), depth)  # eval mode: deterministic
    small = DepthEstimator.load(ckpt, camera=CameraModel().resized(64, 48))
    assert small.predict(frame[:48, :64]).shape == (48, 64)


def test_wrong_image_is_a_clear_error(ckpt: Path) -> None:
    est = DepthEstimator.load(ckpt)
    with pytest.raises(DepthInputError, match="320x240"):
        est.predict(np.zeros((100, 100, 3), np.uint8))
    with pytest.raises(DepthInputError, match="uint8"):
        est.predict(np.zeros((240, 320, 3), np.float32))
    with pytest.raises(DepthInputError, match=r"\(H, W, 3\)"):
        est.predict(np.zeros((240, 320), np.uint8))


def test_wrong_checkpoint_is_a_clear_error(ckpt: Path, tmp_path: Path) -> None:
    with pytest.raises(DepthCheckpointError, match="does not exist"):
        DepthEstimator.load(tmp_path / "missing.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DepthCheckpointError, match=r"not a uav-oa depth checkpoint \(not a PyTorch file\)"):
        DepthEstimator.load(junk)
    other = tmp_path / "control.pt"
    torch.save({"network": {"w": torch.zeros(2)}, "config": {"lstm": 512}}, other)  # e.g. a controller's file
    with pytest.raises(DepthCheckpointError, match="not a uav-oa depth checkpoint"):
        DepthEstimator.load(other)
    bad = torch.load(ckpt, weights_only=True)
    bad["generator_config"]["base_filters"] = 8  # weights no longer fit the config
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(DepthCheckpointError, match="do not match"):
        DepthEstimator.load(tmp_path / "bad.pt")


def test_predict_images_writes_pngs_at_the_input_size(ckpt: Path, tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    a, b = tmp_path / "in" / "a.png", tmp_path / "in" / "photo.jpg"
    a.parent.mkdir()
    cv2.imwrite(str(a), rng.integers(0, 256, (50, 70, 3), dtype=np.uint8))
    cv2.imwrite(str(b), rng.integers(0, 256, (90, 40, 3), dtype=np.uint8))
    written = predict_images([a, b], tmp_path / "out", metric=True, checkpoint=ckpt)
    assert [p.relative_to(tmp_path / "out").as_posix() for p in written] == [
        "a.png", "depth_mm/a.png", "photo.png", "depth_mm/photo.png"]
    color = cv2.imread(str(tmp_path / "out" / "photo.png"), cv2.IMREAD_UNCHANGED)
    assert color is not None
    assert color.shape == (90, 40, 3) and color.dtype == np.uint8
    mm = cv2.imread(str(tmp_path / "out" / "depth_mm" / "a.png"), cv2.IMREAD_UNCHANGED)
    assert mm is not None
    assert mm.shape == (50, 70) and mm.dtype == np.uint16
    assert int(mm.min()) >= 300 and int(mm.max()) <= 10_000


def test_predict_cli_and_unreadable_image(ckpt: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    img = tmp_path / "x.png"
    cv2.imwrite(str(img), np.full((30, 30, 3), 128, np.uint8))
    rc = main(["depth", "predict", str(img), "--out", str(tmp_path / "o"), "--checkpoint", str(ckpt), "--json"])
    assert rc == 0
    files = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["files"]
    assert files == [str(tmp_path / "o" / "x.png")]
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"\xff\xd8 definitely not a jpeg")
    with pytest.raises(DepthInputError, match=r"broken\.jpg"):
        predict_images([bad], tmp_path / "o2", checkpoint=ckpt)
    rc = main(["depth", "predict", str(bad), "--out", str(tmp_path / "o2"), "--checkpoint", str(ckpt)])
    err = capsys.readouterr().err
    assert rc == 2 and "broken.jpg" in err and "Traceback" not in err
    assert not (tmp_path / "o2").exists()  # nothing written when an input is unreadable


def test_bench_reports_the_contract_keys(ckpt: Path) -> None:
    from models.depth.bench import bench_depth

    r = bench_depth(ckpt, threads=1, seconds=0.01, views_per_world=1)
    for key in ("fps", "reference_fps", "ratio", "input_hw", "threads", "delta1"):
        assert key in r
    assert r["input_hw"] == [32, 32] and r["threads"] == 1 and r["delta1_views"] == 6
    assert r["ratio"] == pytest.approx(r["fps"] / r["reference_fps"]) and 0.0 <= r["delta1"] <= 1.0


def test_predicted_depth_wrapper_and_control_eval(ckpt: Path) -> None:
    from flight.policy import StraightPolicy
    from models.depth.control_eval import PredictedDepth, steps_until_collision
    from sim.env import EnvConfig, UavOAEnv

    est = DepthEstimator.load(ckpt)
    env = PredictedDepth(UavOAEnv("Env-6", EnvConfig(rgb_size=(64, 48))), est)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["depth"].shape == (84, 84) and obs["depth"].dtype == np.float32
        assert float(obs["depth"].min()) >= 0.03 - 1e-6 and float(obs["depth"].max()) <= 1.0
    finally:
        env.close()
    plain = UavOAEnv("Env-6")
    with pytest.raises(TypeError, match="rgb_size"):
        PredictedDepth(plain, est)
    plain.close()
    # the straight policy ignores what it sees: same steps with true and predicted depth
    r = steps_until_collision(StraightPolicy(), est, worlds=("Env-6",), episodes=1, rgb_size=(64, 48))
    row = r["steps_until_collision"]["Env-6"]
    assert row["true"]["mean"] == row["predicted"]["mean"] >= 1 and row["ratio"] == 1.0


def test_onnxruntime_backend_matches_torch(ckpt: Path) -> None:
    """The default backend (ONNX Runtime, traced at load) gives torch's depth to float rounding."""
    ort_est = DepthEstimator.load(ckpt)
    torch_est = DepthEstimator.load(ckpt, backend="torch")
    assert (ort_est.backend, torch_est.backend) == ("onnxruntime", "torch")
    frames = np.random.default_rng(1).integers(0, 256, (3, 240, 320, 3), dtype=np.uint8)
    for frame in frames:
        a, b = ort_est.predict(frame), torch_est.predict(frame)
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)
    assert not np.allclose(ort_est.predict(frames[0]), ort_est.predict(frames[1]))  # it reads the frame


def test_unknown_backend_is_a_clear_error(ckpt: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown inference backend 'tensorrt'.*onnxruntime, torch"):
        DepthEstimator.load(ckpt, backend="tensorrt")
