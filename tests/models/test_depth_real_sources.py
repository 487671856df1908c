"""Real RGB-D sources: the source syntax, TUM and pairs folders built in their real layouts, timestamp matching,
masked depth, calibration files, the camera mapping, and one clear error per bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from real_rgbd import INTR, H, W, raw_depth, rgb_image, write_depth, write_pairs, write_rgb, write_tum

from flight.camera import CameraModel
from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.calib import load_calib
from models.depth.real.camera import Intrinsics, parse_intrinsics
from models.depth.real.depth import decode_depth
from models.depth.real.kinds import KINDS, open_source, open_sources
from models.depth.real.mapping import embed_image, model_focal, network_pair, project, unembed_depth, unproject
from models.depth.real.matching import match_nearest, parse_associations, parse_list
from models.depth.real.spec import parse_source

# ---- the source text ----------------------------------------------------------------------------


def test_source_text_keeps_commas_inside_values() -> None:
    spec = parse_source("tum:/data/office,scale=1000,intrinsics=615,615,320,240,name=office", KINDS)
    assert (spec.kind, spec.path) == ("tum", "/data/office")
    assert spec.options == {"scale": "1000", "intrinsics": "615,615,320,240", "name": "office"}
    assert parse_source("some/dir", KINDS).kind is None
    assert parse_source("C:/data", KINDS).path == "C:/data"  # a drive letter is not a kind
    assert parse_intrinsics("615,616,320,240") == Intrinsics(615, 616, 320, 240)


@pytest.mark.parametrize(("text", "match"), [
    ("tmu:/data", "unknown kind 'tmu'"),
    ("tum:,scale=1", "no path"),
    ("tum:/d,scale=1,scale=2", "scale= given twice"),
    ("tum:/d,scale=", "scale= has no value"),
])
def test_bad_source_text_is_one_clear_error(text: str, match: str) -> None:
    with pytest.raises(DepthInputError, match=match):
        parse_source(text, KINDS)


def test_bad_options_are_clear_errors(tmp_path: Path) -> None:
    root = write_tum(tmp_path / "t")
    with pytest.raises(DepthInputError, match=r"intrinsics=fx,fy,cx,cy: expected 4 comma-separated numbers, got '6"):
        open_source(f"tum:{root},intrinsics=615,615,320")
    with pytest.raises(DepthInputError, match="neither was given"):
        open_source(f"tum:{root}")
    with pytest.raises(DepthInputError, match="tum sources take no fov= option"):
        open_source(f"tum:{root},{INTR},fov=90")
    with pytest.raises(DepthInputError, match="pairs sources take no tolerance="):
        open_source(f"pairs:{write_pairs(tmp_path / 'p')},{INTR},tolerance=1")
    with pytest.raises(DepthInputError, match=r"scale= .* must be > 0"):
        open_source(f"tum:{root},{INTR},scale=0")
    with pytest.raises(DepthInputError, match="focal lengths must be > 0"):
        open_source(f"tum:{root},intrinsics=0,60,31.5,23.5")
    with pytest.raises(DepthInputError, match="both named 't'"):
        open_sources([f"tum:{root},{INTR}", f"{root},{INTR}"])


# ---- pure logic -------------------------------------------------------------------------------


def test_nearest_timestamp_matching_within_tolerance() -> None:
    rgb = [0.00, 0.10, 0.20, 0.30]
    depth = [0.012, 0.095, 0.104, 0.50]  # 0.095 and 0.104 both near 0.10; 0.50 near nothing; 0.20, 0.30 unmatched
    assert match_nearest(rgb, depth, 0.02) == [(0, 0), (1, 2)]  # 0.104 is nearer 0.10 than 0.095 is
    assert match_nearest(rgb, depth, 0.01) == [(1, 2)]
    assert match_nearest(rgb, depth, 0.0) == []
    assert match_nearest([0.0, 0.02], [0.011], 0.02) == [(1, 0)]  # one to one: the depth frame goes to the nearer
    assert match_nearest([0.3, 0.1], [0.1, 0.3], 0.0) == [(0, 1), (1, 0)]  # unsorted input


def test_list_files_parse_and_name_the_bad_line() -> None:
    body = "# comment\n\n1.5 rgb/a.png\n00.25 rgb/b.png extra\n"
    assert [(f.time, f.path) for f in parse_list(body, "rgb.txt")] == [(1.5, "rgb/a.png"), (0.25, "rgb/b.png")]
    rows = parse_associations("1 rgb/a.png 1.01 depth/a.png\n", "assoc.txt")
    assert rows[0][0].path == "rgb/a.png" and rows[0][1].time == 1.01
    with pytest.raises(DepthDatasetError, match=r"assoc.txt line 2: expected 'rgb_time rgb_path"):
        parse_associations("1 a 1 b\n2 rgb/b.png\n", "assoc.txt")
    with pytest.raises(DepthDatasetError, match=r"rgb.txt line 1: 'x1' is not a timestamp"):
        parse_list("x1 rgb/a.png\n", "rgb.txt")


def test_invalid_depth_is_masked_not_far() -> None:
    raw = np.array([[0, 65535, 5000, 60000], [1, 50000, 1500, 2500]], np.uint16)
    depth, valid = decode_depth(raw, 5000.0)
    assert valid.tolist() == [[False, False, True, False], [True, True, True, True]]  # 60000/5000 = 12 m > 10 m
    assert np.isnan(depth[~valid]).all()
    assert depth[0, 2] == pytest.approx(1.0) and depth[1, 1] == pytest.approx(10.0)
    _, near_cut = decode_depth(raw, 5000.0, (0.4, 10.0))
    assert not near_cut[1, 0] and not near_cut[1, 2] and near_cut[1, 3]  # 0.0002 m and 0.3 m below 0.4 m


# ---- folders in the real layouts ----------------------------------------------------------------


def test_tum_associations_read_back(tmp_path: Path) -> None:
    src = open_source(f"tum:{write_tum(tmp_path / 'office')},{INTR}")
    assert (src.kind, src.name, len(src)) == ("tum", "office", 3)
    pairs = list(src)
    for k, p in enumerate(pairs):
        assert np.array_equal(p.rgb, rgb_image(k))  # BGR on disk, RGB in memory
        assert p.name.startswith("rgb/") and p.depth_m.dtype == np.float32
        assert p.valid[1:].all() and not p.valid[0, :3].any() and p.valid[0, 3:].all()
        assert np.isnan(p.depth_m[0, :3]).all()
        assert np.allclose(p.depth_m[p.valid], 1.0 + k)
        assert p.intrinsics == Intrinsics(60, 60, 31.5, 23.5)


def test_tum_lists_matched_by_timestamp(tmp_path: Path) -> None:
    root = write_tum(tmp_path / "lists", n=4, units_per_m=1000.0, lists=True, depth_offset_s=0.015)
    src = open_source(f"{root},scale=1000,{INTR}")  # detected as tum
    assert src.kind == "tum" and len(src) == 4
    assert np.allclose(src.read(2).depth_m[5:], 3.0)
    with pytest.raises(DepthDatasetError, match=r"no colour frame .* within 0.01 s"):
        open_source(f"tum:{root},scale=1000,tolerance=0.01,{INTR}")


def test_pairs_folder_read_back(tmp_path: Path) -> None:
    src = open_source(f"{write_pairs(tmp_path / 'p', ('b', 'a'))},{INTR},name=mine")
    assert (src.kind, src.name, len(src)) == ("pairs", "mine", 2)
    a, b = list(src)
    assert (a.name, b.name) == ("a", "b")  # sorted by name
    assert np.allclose(a.depth_m[1:], 2.0) and np.allclose(b.depth_m[1:], 1.0)  # millimetres by default
    assert not a.valid[0, :3].any()


def test_layout_errors_name_the_folder_or_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DepthDatasetError, match=r"empty: cannot tell the kind"):
        open_source(f"{empty},{INTR}")
    with pytest.raises(DepthDatasetError, match=r"empty: no associations.txt, nor rgb.txt and depth.txt"):
        open_source(f"tum:{empty},{INTR}")
    with pytest.raises(DepthDatasetError, match=r"empty: no NAME.rgb.png \+ NAME.depth.png pairs"):
        open_source(f"pairs:{empty},{INTR}")
    with pytest.raises(DepthDatasetError, match="no such folder"):
        open_source(f"tum:{tmp_path / 'missing'},{INTR}")
    root = write_tum(tmp_path / "t")
    (root / "associations.txt").write_text("# nothing\n")
    with pytest.raises(DepthDatasetError, match=r"associations.txt: lists no pairs"):
        open_source(f"tum:{root},{INTR}")
    root = write_tum(tmp_path / "gone")
    victim = sorted((root / "depth").iterdir())[1]
    victim.unlink()
    with pytest.raises(DepthDatasetError, match=rf"{victim.name}: listed in .*associations.txt but does not exist"):
        open_source(f"tum:{root},{INTR}")
    both = write_pairs(write_tum(tmp_path / "both"))
    with pytest.raises(DepthDatasetError, match="ambiguous, it looks like tum and pairs"):
        open_source(f"{both},{INTR}")
    assert open_source(f"pairs:{both},{INTR}").kind == "pairs"
    orphan = write_pairs(tmp_path / "orphan")
    (orphan / "b.depth.png").unlink()
    with pytest.raises(DepthDatasetError, match=r"b.rgb.png: has no b.depth.png beside it"):
        open_source(f"pairs:{orphan},{INTR}")


def test_image_errors_name_the_file(tmp_path: Path) -> None:
    root = write_pairs(tmp_path / "p", ("a",))
    src = open_source(f"pairs:{root},{INTR}")
    assert cv2.imwrite(str(root / "a.depth.png"), np.full((H, W), 100, np.uint8))
    with pytest.raises(DepthInputError, match=r"a.depth.png: depth image must be 16-bit single-channel, got 8-bit"):
        src.read(0)
    assert cv2.imwrite(str(root / "a.depth.png"), np.full((H // 2, W // 2), 1000, np.uint16))
    with pytest.raises(DepthInputError, match=r"a.depth.png: depth is 32x24 but its colour image .*a.rgb.png is 64x48"):
        src.read(0)
    (root / "a.depth.png").write_bytes(b"not a png")
    with pytest.raises(DepthInputError, match=r"a\.depth\.png: depth image is not a file OpenCV can decode"):
        src.read(0)
    write_depth(root / "a.depth.png", raw_depth(0, 1000.0))
    assert cv2.imwrite(str(root / "a.rgb.png"), np.zeros((H, W, 3), np.uint16))
    with pytest.raises(DepthInputError, match=r"a\.rgb\.png: colour image must be 8-bit"):
        src.read(0)
    write_rgb(root / "a.rgb.png", rgb_image(0))
    with pytest.raises(DepthInputError, match=r"a.rgb.png: principal point cx=320, cy=240 .* outside the 64x48 image"):
        open_source(f"pairs:{root},intrinsics=615,615,320,240").read(0)


# ---- calibration files ------------------------------------------------------------------------


ROS_YAML = """image_width: 64
image_height: 48
camera_name: front
camera_matrix:
  rows: 3
  cols: 3
  data: [60.0, 0.0, 31.5, 0.0, 61.0, 23.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.1, 0.02, 0.001, -0.001, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
"""


def test_calibration_files(tmp_path: Path) -> None:
    ros = tmp_path / "ros.yaml"
    ros.write_text(ROS_YAML)
    intr = load_calib(ros)
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.size) == (60.0, 61.0, 31.5, 23.5, (64, 48))
    assert intr.distortion == (-0.1, 0.02, 0.001, -0.001, 0.0) and intr.distorted
    ocv = tmp_path / "ocv.yml"
    fs = cv2.FileStorage(str(ocv), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 64)
    fs.write("image_height", 48)
    fs.write("camera_matrix", intr.matrix)
    fs.write("distortion_coefficients", np.asarray(intr.distortion).reshape(1, 5))
    fs.release()
    same = load_calib(ocv)
    assert (same.fx, same.fy, same.cx, same.cy, same.size) == (60.0, 61.0, 31.5, 23.5, (64, 48))
    assert np.allclose(same.distortion, intr.distortion)
    fisheye = tmp_path / "fisheye.yaml"
    fisheye.write_text(ROS_YAML.replace("plumb_bob", "equidistant"))
    with pytest.raises(DepthInputError, match="distortion_model 'equidistant' is not supported"):
        load_calib(fisheye)
    with pytest.raises(DepthInputError, match="no such file"):
        load_calib(tmp_path / "none.yaml")
    src = open_source(f"pairs:{write_pairs(tmp_path / 'p')},calib={ros}")
    assert src.read(0).intrinsics.distorted
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text(ROS_YAML.replace("image_width: 64", "image_width: 640"))
    with pytest.raises(DepthInputError, match=r"a.rgb.png: image is 64x48 but calib=.*wrong.yaml is for 640x48"):
        open_source(f"pairs:{tmp_path / 'p'},calib={wrong}").read(0)
    with pytest.raises(DepthInputError, match="not both"):
        open_source(f"pairs:{tmp_path / 'p'},calib={ros},{INTR}")


def test_distortion_round_trip() -> None:
    intr = Intrinsics(60.0, 61.0, 31.5, 23.5, (-0.1, 0.02, 0.001, -0.001, 0.0))
    u, v = np.meshgrid(np.arange(0, 64, 7.0), np.arange(0, 48, 5.0))
    x, y = unproject(u, v, intr)
    assert not np.allclose(x, (u - 31.5) / 60.0, atol=1e-3)  # the distortion moves the rays
    pu, pv = project(x, y, intr)
    assert np.allclose(pu, u, atol=0.01) and np.allclose(pv, v, atol=0.01)


# ---- the camera mapping -----------------------------------------------------------------------


def test_embed_is_the_identity_for_the_models_own_camera() -> None:
    cam = CameraModel()
    intr = Intrinsics(*model_focal(cam))
    img = np.random.default_rng(0).integers(0, 256, (cam.height, cam.width, 3), dtype=np.uint8)
    assert np.array_equal(embed_image(img, intr, cam), img)
    depth = np.random.default_rng(1).uniform(1, 5, (cam.height, cam.width)).astype(np.float32)
    assert np.allclose(unembed_depth(depth, intr, cam.width, cam.height, cam), depth)


def test_a_narrow_camera_fills_the_central_region() -> None:
    cam = CameraModel()  # 90 deg over 320 px: 160 px per unit tangent
    intr = Intrinsics(615.0, 615.0, 319.5, 239.5)  # 640x480 at 615 px: 166 x 125 px of the model's frame
    frame = embed_image(np.full((480, 640, 3), 200, np.uint8), intr, cam, fill="black")
    assert frame.shape == (240, 320, 3)
    cols, rows = np.flatnonzero(frame[120, :, 0] > 100), np.flatnonzero(frame[:, 160, 0] > 100)
    assert (cols.min(), cols.max()) == (77, 242) and (rows.min(), rows.max()) == (58, 181)
    assert (frame[0, 0] == 0).all()
    assert (embed_image(np.full((480, 640, 3), 200, np.uint8), intr, cam)[0, 0] == 200).all()  # edge fill
    depth = np.full((240, 320), 2.5, np.float32)
    back = unembed_depth(depth, intr, 640, 480, cam)
    assert back.shape == (480, 640) and np.allclose(back, 2.5)
    wide = Intrinsics(100.0, 100.0, 319.5, 239.5)  # 145 deg: beyond the model's 90 deg at the sides
    back = unembed_depth(depth, wide, 640, 480, cam)
    assert np.isnan(back[240, 0]) and back[240, 320] == pytest.approx(2.5)


def test_network_pair_keeps_masked_depth_masked(tmp_path: Path) -> None:
    src = open_source(f"pairs:{write_pairs(tmp_path / 'p')},{INTR}")
    pair = src.read(1)
    net = network_pair(pair, CameraModel(), 32)
    assert net.rgb.shape == (32, 32, 3) and net.depth_m.shape == (32, 32) and net.rgb.dtype == np.uint8
    assert np.allclose(net.depth_m[net.valid], 2.0)
    assert not net.valid.all() and np.isnan(net.depth_m[~net.valid]).all()  # the frame around the image: unknown
    assert not np.isinf(net.depth_m).any()
