"""`uav-oa fly --camera-info FILE`: a wide, distorted camera is remapped to the 90-degree training camera, a
narrower one is refused in one line before anything connects, and bad calibration files are clear errors."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from flight.camera import CameraModel
from gcs_plugin.camera_info import load_camera_fit
from gcs_plugin.errors import PluginError, VideoError
from gcs_plugin.frame_checks import to_camera_model
from gcs_plugin.pipeline import Perception
from gcs_plugin.video import Frame
from models.depth.real.mapping import model_focal
from uav_oa.cli import main

ROOT = Path(__file__).resolve().parents[2]
DISTORTION = (-0.22, 0.05, 0.0005, -0.0004, 0.0)
"""A wide lens's barrel distortion (OpenCV's k1, k2, p1, p2, k3)."""


def ros_yaml(path: Path, fx: float, fy: float, cx: float, cy: float, size: tuple[int, int] | None = (640, 480),
             distortion: tuple[float, ...] = (0.0,) * 5) -> Path:
    """A ROS camera_info YAML as camera_calibration writes it."""
    lines = [] if size is None else [f"image_width: {size[0]}", f"image_height: {size[1]}"]
    lines += ["camera_name: front", "camera_matrix:", "  rows: 3", "  cols: 3",
              f"  data: [{fx}, 0, {cx}, 0, {fy}, {cy}, 0, 0, 1]", "distortion_model: plumb_bob",
              "distortion_coefficients:", "  rows: 1", "  cols: 5", f"  data: [{', '.join(map(str, distortion))}]"]
    path.write_text("\n".join(lines) + "\n")
    return path


def scene(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """What a ray ``(x, y, 1)`` sees: a smooth pattern on the image plane, RGB uint8."""
    r = 128 + 90 * np.sin(2 * np.pi * x / 0.35) * np.cos(2 * np.pi * y / 0.3)
    g = 128 + 90 * np.cos(2 * np.pi * (x + y) / 0.5)
    b = 60 + 150 * (np.clip(x, -1.5, 1.5) + 1.5) / 3.0
    return np.clip(np.stack([r, g, b], axis=-1), 0, 255).astype(np.uint8)


def model_view(cam: CameraModel) -> np.ndarray:
    fx, fy, cx, cy = model_focal(cam)
    i, j = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    return scene((i - cx) / fx, (j - cy) / fy)


def camera_view(fx: float, fy: float, cx: float, cy: float, size: tuple[int, int],
                distortion: tuple[float, ...]) -> np.ndarray:
    """The scene through a real lens: each pixel shows the ray its distorted position undistorts to."""
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    k = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    xy = cv2.undistortPoints(np.stack([u, v], -1).reshape(-1, 1, 2), k, np.asarray(distortion)).reshape(h, w, 2)
    return scene(xy[..., 0], xy[..., 1])


def test_a_wide_distorted_camera_is_remapped_to_the_training_camera(tmp_path: Path) -> None:
    cam = CameraModel()
    intr = (250.0, 250.0, 322.0, 237.0)
    fit = load_camera_fit(ros_yaml(tmp_path / "wide.yaml", *intr, distortion=DISTORTION), cam)
    hfov, vfov = fit.fov_deg
    assert hfov > 100 and vfov > cam.vfov_deg
    frame = camera_view(*intr, (640, 480), DISTORTION)
    want = model_view(cam).astype(np.float64)
    mapped = fit(frame)
    assert mapped.shape == (240, 320, 3) and mapped.dtype == np.uint8
    err = np.abs(mapped.astype(np.float64) - want)
    assert err.mean() < 3.0  # grey levels: the training camera's view, distortion undone
    cropped = np.abs(to_camera_model(frame, cam).astype(np.float64) - want)  # the crop without --camera-info
    assert cropped.mean() > 10 * err.mean()


def test_perception_feeds_the_depth_network_the_remapped_frame(tmp_path: Path) -> None:
    cam = CameraModel()
    fit = load_camera_fit(ros_yaml(tmp_path / "wide.yaml", 250.0, 250.0, 319.5, 239.5), cam)
    seen: list[np.ndarray] = []

    def depth(image: np.ndarray) -> np.ndarray:
        seen.append(image)
        return np.full(image.shape[:2], 3.0, np.float32)

    frame = Frame(camera_view(250.0, 250.0, 319.5, 239.5, (640, 480), (0.0,) * 5), 1, None, time.monotonic(),
                  time.time())
    result = Perception(None, cam, depth, frame_map=fit).process(frame)  # type: ignore[arg-type]  # no source: one frame
    assert seen[0].shape == (240, 320, 3) and np.array_equal(seen[0], fit(frame.image))
    assert result.depth_m.shape == (240, 320)
    fit.check_frame(frame.image, "jpeg+udp://x")
    with pytest.raises(VideoError, match=r"frames are 320x240 but --camera-info .*wide.yaml is for 640x480"):
        fit.check_frame(np.zeros((240, 320, 3), np.uint8), "jpeg+udp://x")


def test_a_narrower_camera_is_refused_before_anything_connects(tmp_path: Path, udp_port: int) -> None:
    """A RealSense colour camera (55 x 43 deg) on a 90-degree controller: one error line, nothing flown."""
    narrow = ros_yaml(tmp_path / "realsense.yaml", 615.0, 615.0, 319.5, 239.5)
    bag = tmp_path / "bag"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "uav_oa.cli", "fly", "--camera-info", str(narrow), "--url",
                           f"udpin://127.0.0.1:{udp_port}", "--bag", str(bag), "--quiet"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    elapsed = time.monotonic() - t0
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, proc.stderr
    assert lines[0] == (f"uav-oa: error: --camera-info {narrow}: the camera sees 55.0 x 42.6 deg, narrower than the "
                        "controller's 90 x 73.7 deg training camera; it can fly only a camera at least that wide (a "
                        "controller trained for this camera would be needed)")
    assert not bag.exists()  # the bag appears once a vehicle is connected
    assert elapsed < 120


@pytest.mark.parametrize(("name", "text", "match"), [
    ("missing.yaml", None, r"--camera-info .*missing.yaml: no such file"),
    ("broken.yaml", "camera_matrix: [615, 0\n  - oops", r"--camera-info: .*broken.yaml: not YAML"),
    ("nokey.yaml", "image_width: 640\nimage_height: 480\n", r"--camera-info: .*nokey.yaml: not a camera calibration"),
    ("opencv.yml", "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n",
     r"--camera-info: .*opencv.yml: (no 3x3 camera_matrix|not an OpenCV calibration file)"),
])
def test_calibration_files_that_do_not_parse(tmp_path: Path, name: str, text: str | None, match: str) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(PluginError, match=match):
        load_camera_fit(path)


def test_calibrations_that_do_not_fit_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(PluginError, match=r"nosize.yaml: records no image size"):
        load_camera_fit(ros_yaml(tmp_path / "nosize.yaml", 250.0, 250.0, 319.5, 239.5, size=None))
    with pytest.raises(PluginError, match=r"principal point cx=700, cy=239.5 .* lies outside the 640x480 image"):
        load_camera_fit(ros_yaml(tmp_path / "offcentre.yaml", 250.0, 250.0, 700.0, 239.5))
    with pytest.raises(PluginError, match=r"sees 100.0 x 67.7 deg, narrower than the controller's 90 x 73.7 deg"):
        load_camera_fit(ros_yaml(tmp_path / "hd.yaml", 537.0, 537.0, 639.5, 359.5, size=(1280, 720)))  # too flat
    wide = ros_yaml(tmp_path / "wide.yaml", 250.0, 250.0, 319.5, 239.5)
    assert main(["fly", "--camera-info", str(wide), "--depth-source", "true"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["uav-oa: error: --camera-info remaps a colour camera; --depth-source true flies the SITL's depth "
                   "stream"]
    ocv = tmp_path / "ocv.yml"  # an OpenCV FileStorage: the same parser as the depth sources
    fs = cv2.FileStorage(str(ocv), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", np.array([[250.0, 0, 319.5], [0, 250.0, 239.5], [0, 0, 1]]))
    fs.write("distortion_coefficients", np.asarray(DISTORTION).reshape(1, 5))
    fs.release()
    assert load_camera_fit(ocv).intrinsics.distortion == pytest.approx(DISTORTION)
