"""The camera a depth image comes from: `depth predict --camera` maps each image into the network's camera as
`depth evaluate --real` does, and a camera outside the 50-100 degrees the network serves, intrinsics that do
not fit the image or a calibration that does not parse are one `uav-oa: error:` line naming the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from real_rgbd import H, W, rgb_image, write_pairs, write_rgb

from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.errors import DepthInputError
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.real.calib import camera_option
from models.depth.real.camera import Intrinsics
from models.depth.real.kinds import open_source
from uav_oa.cli import main

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    return save_atomic(generator_checkpoint(gen, {"seed": 0}, half=True), tmp_path_factory.mktemp("ckpt") / "g.pt")


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The one ``uav-oa:`` line on stderr (progress lines aside), with no traceback."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("uav-oa:")]
    assert len(lines) == 1 and lines[0].startswith("uav-oa: error: ") and "Traceback" not in err, err
    assert err.rstrip().endswith(lines[0])  # the last line: nothing of the error follows it
    return lines[0]


def test_field_of_view_with_and_without_distortion() -> None:
    plain = Intrinsics(32.0, 32.0, 31.5, 23.5)  # 64 px at f = 32: 90 deg
    assert plain.undistorted_fov_deg(W, H) == pytest.approx((90.0, 2 * np.degrees(np.arctan(24 / 32))))
    barrel = Intrinsics(32.0, 32.0, 31.5, 23.5, (-0.2, 0.04, 0.0, 0.0, 0.0))
    assert barrel.undistorted_fov_deg(W, H)[0] > 95.0  # undone, barrel distortion showed more than 90 deg


@pytest.mark.parametrize(("intr", "fov"), [("20,20,31.5,23.5", "116.0"), ("200,200,31.5,23.5", "18.2")])
def test_a_camera_outside_the_supported_range_is_refused(tmp_path: Path, ckpt: Path, intr: str, fov: str,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    root = write_pairs(tmp_path / "p")
    with pytest.raises(DepthInputError, match=rf"a.rgb.png: intrinsics= gives this 64x48 image a horizontal field of "
                                              rf"view of {fov} deg, outside the 50-100 deg the depth network supports"):
        open_source(f"pairs:{root},intrinsics={intr}").read(0)
    assert main(["depth", "evaluate", "--real", f"pairs:{root},intrinsics={intr}", "--checkpoint", str(ckpt),
                 "--out", str(tmp_path / "out")]) == 2
    assert f"field of view of {fov} deg" in _one_error_line(capsys)


def test_predict_maps_each_image_through_its_camera(tmp_path: Path, ckpt: Path) -> None:
    img = tmp_path / "in" / "frame.png"
    write_rgb(img, rgb_image(3))
    common = [str(img), "--checkpoint", str(ckpt), "--metric"]
    assert main(["depth", "predict", *common, "--out", str(tmp_path / "squash")]) == 0
    assert main(["depth", "predict", *common, "--out", str(tmp_path / "mapped"),
                 "--camera", "intrinsics=60,60,31.5,23.5"]) == 0
    assert main(["depth", "predict", *common, "--out", str(tmp_path / "wide"),
                 "--camera", "intrinsics=29,29,31.5,23.5"]) == 0
    squash, mapped, wide = (cv2.imread(str(tmp_path / d / "depth_mm" / "frame.png"), cv2.IMREAD_UNCHANGED)
                            for d in ("squash", "mapped", "wide"))
    assert mapped.shape == (H, W) and mapped.dtype == np.uint16
    assert ((mapped >= 300) & (mapped <= 10000)).all()  # a 56-degree camera: the network sees every pixel
    assert not np.array_equal(mapped, squash)  # mapped into the 90-degree camera, not squashed
    # 96 x 79 deg: the sides and the top and bottom rows lie beyond the network's 90 x 74 deg
    assert (wide[:, 0] == 0).all() and (wide[0] == 0).all() and (wide[H // 2, 3 : W - 3] >= 300).all()
    coloured = cv2.imread(str(tmp_path / "wide" / "frame.png"))
    assert (coloured[:, 0] == 0).all() and (coloured[H // 2, W // 2] > 0).any()


def test_predict_camera_errors_name_what_is_wrong(tmp_path: Path, ckpt: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    img = tmp_path / "frame.png"
    write_rgb(img, rgb_image(0))
    calib = tmp_path / "ros.yaml"
    calib.write_text("image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
                     "  data: [60, 0, 31.5, 0, 60, 23.5, 0, 0, 1]\ndistortion_model: plumb_bob\n"
                     "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n")
    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("camera_matrix: {data: [60, 0\n")
    cases = [
        ("intrinsics=60,60,31.5", "--camera intrinsics=fx,fy,cx,cy: expected 4 comma-separated numbers"),
        ("focal=60", "--camera 'focal=60': expected intrinsics=fx,fy,cx,cy or calib=FILE"),
        ("intrinsics=60,60,100,23.5", f"{img}: principal point cx=100, cy=23.5 (intrinsics=) lies outside the 64x48"),
        (f"calib={calib}", f"{img}: image is 64x48 but calib={calib} is for 640x480"),
        (f"calib={garbage}", f"{garbage}: not YAML"),
        (f"calib={tmp_path / 'none.yaml'}", "none.yaml: no such file"),
    ]
    for camera, message in cases:
        out = tmp_path / "out"
        assert main(["depth", "predict", str(img), "--out", str(out), "--checkpoint", str(ckpt),
                     "--camera", camera]) == 2
        assert message in _one_error_line(capsys), camera
        assert not out.exists()  # nothing written


def test_camera_option_takes_the_source_syntax(tmp_path: Path) -> None:
    assert camera_option("intrinsics=615,615,320,240") == Intrinsics(615, 615, 320, 240)
    with pytest.raises(DepthInputError, match="expected intrinsics="):
        camera_option("calib=")
