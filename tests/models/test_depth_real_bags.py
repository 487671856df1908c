"""``bag:PATH`` real RGB-D sources: ROS 1 and ROS 2 bags (MCAP, sqlite3) written with rosbags' writers, raw and
compressed images (JPEG, compressedDepth 16UC1 and 32FC1), pairing by stamp, intrinsics from CameraInfo, topics
found by type or named, `uav-oa depth evaluate --real bag:` as a real process, and one clear error per bad bag."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from real_rgbd import H, W, rgb_image
from rgbd_bags import (
    COLOUR,
    CX,
    CY,
    DEPTH,
    FX,
    FY,
    INFO,
    compressed_depth_payload,
    msgs,
    rgbd_bag,
    rgbd_streams,
    write_bag,
)

from bags.images import compressed_depth, inverse_depth_to_metres
from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.real.bag_stream import PairStream
from models.depth.real.bag_topics import COMPRESSED, IMAGE, ImageTopic, choose_topics
from models.depth.real.kinds import open_source

torch.set_num_threads(1)


def check_pairs(src: Any, exact_rgb: bool = True, depth_atol: float = 1e-6) -> None:
    """The three pairs of :func:`rgbd_bags.rgbd_streams`: colour k, 1 + k metres, the first row's readings masked."""
    assert (src.kind, len(src)) == ("bag", 3)
    for k, pair in enumerate(src):
        if exact_rgb:
            assert np.array_equal(pair.rgb, rgb_image(k))
        else:  # JPEG
            assert pair.rgb.shape == (H, W, 3) and np.abs(pair.rgb.astype(int) - rgb_image(k)).mean() < 3.0
        assert pair.depth_m.dtype == np.float32 and pair.depth_m.shape == (H, W)
        assert not pair.valid[0, :3].any() and np.isnan(pair.depth_m[0, :3]).all()
        assert pair.valid[1:].all() and pair.valid[0, 3:].all()
        assert np.allclose(pair.depth_m[pair.valid], 1.0 + k, atol=depth_atol)


# ---- reading bags back ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("fmt", "colour", "depth"), [
    ("mcap", "rgb8", "16UC1"),
    ("sqlite3", "rgb8", "32FC1"),
    ("ros1", "bgr8", "16UC1"),
])
def test_image_bags_read_back_with_the_camera_info(tmp_path: Path, fmt: str, colour: str, depth: str) -> None:
    bag = rgbd_bag(tmp_path / "office", fmt, colour=colour, depth=depth)
    src = open_source(f"bag:{bag}")
    assert src.name == bag.name
    check_pairs(src)
    intr = src.read(0).intrinsics
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.size) == (FX, FY, CX, CY, (W, H))
    assert not intr.distorted and INFO in intr.origin


@pytest.mark.parametrize(("fmt", "depth", "atol"), [("mcap", "cd16", 1e-6), ("ros1", "cd32", 2e-3)])
def test_compressed_bags_read_back(tmp_path: Path, fmt: str, depth: str, atol: float) -> None:
    """JPEG colour with compressedDepth: 16UC1 millimetres, or 32FC1 as quantised inverse depth."""
    bag = rgbd_bag(tmp_path / "oak", fmt, colour="jpeg", depth=depth, depth_topic=DEPTH + "/compressedDepth",
                   colour_topic=COLOUR + "/compressed")
    check_pairs(open_source(f"bag:{bag}"), exact_rgb=False, depth_atol=atol)


def test_compressed_depth_decoding() -> None:
    """The 12-byte header, then the PNG; 32FC1: depth = A / (v - B), 0 is no depth."""
    mm = compressed_depth("16UC1; compressedDepth png", compressed_depth_payload(1, "16UC1"))
    assert mm.dtype == np.uint16 and mm[5, 5] == 2000 and mm[0, 0] == 0 and mm[0, 1] == 65535
    m = compressed_depth("32FC1; compressedDepth", compressed_depth_payload(2, "32FC1"))
    assert m.dtype == np.float32 and m[5, 5] == pytest.approx(3.0, abs=2e-3) and np.isnan(m[0, :3]).all()
    assert inverse_depth_to_metres(np.array([0, 9091], np.uint16), 10100.0, -1009.0)[1] == pytest.approx(1.0)
    for fmt, data, match in (("32FC1; compressedDepth rvl", b"\0" * 20, "RVL is not read"),
                             ("8UC3; compressedDepth png", b"\0" * 20, "not compressedDepth of 16UC1 or 32FC1"),
                             ("16UC1; compressedDepth png", b"\0" * 12 + b"junk", "no PNG after the 12-byte header")):
        with pytest.raises(ValueError, match=match):
            compressed_depth(fmt, data)


def test_pairs_go_by_stamp_not_log_time(tmp_path: Path) -> None:
    """Depth is logged 34 ms after its colour frame but stamped 4 ms after it: the stamps pair them."""
    bag = rgbd_bag(tmp_path / "lag")
    src = open_source(f"bag:{bag},tolerance=0.01")
    assert len(src) == 3 and src.read(2).name == f"{(1_700_000_000_000_000_000 + 200_000_000) * 1e-9:.6f}"
    with pytest.raises(DepthDatasetError, match=r"lag: no colour frame of .* \(4\) has a depth .* within 0.001 s"):
        open_source(f"bag:{bag},tolerance=0.001")


def test_a_realsense_bag_finds_its_topics_by_type_and_takes_names(tmp_path: Path) -> None:
    """Infrared, unaligned depth and a second CameraInfo beside the colour, the aligned depth and its CameraInfo."""
    m = msgs("mcap")
    streams = rgbd_streams(m)
    stamp = streams[0][2][0][1].header.stamp
    t = stamp.sec * 10**9 + stamp.nanosec
    small = np.full((H // 2, W // 2), 3000, np.uint16)
    streams += [
        ("/camera/infra1/image_rect_raw", "sensor_msgs/msg/Image", [(t, m.raw_image(t, np.zeros((H, W), np.uint8),
                                                                                      "mono8"))]),
        ("/camera/depth/image_rect_raw", "sensor_msgs/msg/Image", [(t, m.raw_image(t, small, "16UC1"))]),
        ("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", [(t, m.camera_info(t, W // 2, H // 2))]),
    ]
    bag = write_bag(tmp_path / "d435", "mcap", streams)
    check_pairs(open_source(f"bag:{bag}"))
    with pytest.raises(DepthInputError, match=r"d435: depth /camera/depth/image_rect_raw is 32x24 but colour "
                                              rf"{COLOUR} is 64x48 \(depth must be aligned to colour"):
        open_source(f"bag:{bag},depth=/camera/depth/image_rect_raw")
    named = open_source(f"bag:{bag},rgb={COLOUR},depth={DEPTH},info={INFO},name=mine")
    assert named.name == "mine" and len(named) == 3
    given = open_source(f"bag:{bag},intrinsics=50,50,30,20")
    assert (given.read(0).intrinsics.fx, given.read(1).intrinsics.cy) == (50.0, 20.0)  # the option wins


def test_topic_choice_tables() -> None:
    def img(name: str, enc: str, compressed: bool = False, count: int = 10) -> ImageTopic:
        return ImageTopic(name, COMPRESSED if compressed else IMAGE, count, enc)

    oak = {t.name: t for t in (img("/oak/rgb/image_raw", "bgr8"), img("/oak/stereo/image_raw", "16UC1"),
                               img("/oak/rgb/image_raw/compressed", "jpeg", True),
                               img("/oak/stereo/image_raw/compressedDepth", "16UC1; compressedDepth png", True))}
    chosen = choose_topics(oak, ["/oak/rgb/camera_info", "/oak/stereo/camera_info"], {}, "b")
    assert (chosen.colour, chosen.depth, chosen.info) == ("/oak/rgb/image_raw", "/oak/stereo/image_raw",
                                                          "/oak/rgb/camera_info")  # uncompressed twins win
    assert choose_topics(oak, [], {}, "b").info is None
    twins = {t.name: t for t in (img("/a/image", "rgb8"), img("/b/image", "rgb8"), img("/depth", "32FC1"))}
    with pytest.raises(DepthDatasetError, match=r"b: 2 topics could be the colour images \(/a/image, /b/image\); "
                                                "name one with rgb=TOPIC"):
        choose_topics(twins, [], {}, "b")
    assert choose_topics(twins, [], {"rgb": "/b/image"}, "b").colour == "/b/image"


def test_the_pair_stream_reads_on_buffers_and_restarts() -> None:
    """Pairs (colour i, depth j) from one pass; a depth frame before its colour frame waits; going back restarts."""
    order = [("d", 0, "d0"), ("c", 0, "c0"), ("d", 1, "d1"), ("c", 1, "c1"), ("c", 2, "c2"), ("d", 2, "d2"),
             ("d", 3, "d3"), ("c", 3, "c3")]
    stream = PairStream(lambda: iter(order), "c", "d", [(0, 1), (2, 2), (3, 3)], "x")
    assert stream.pair(0) == ("c0", "d1") and stream.pair(1) == ("c2", "d2") and stream.passes == 1
    assert stream.pair(2) == ("c3", "d3") and stream.pair(0) == ("c0", "d1") and stream.passes == 2
    short = PairStream(lambda: iter(order[:4]), "c", "d", [(0, 0), (3, 3)], "x.bag")
    with pytest.raises(DepthDatasetError, match=r"x.bag: the bag ended before pair 1"):
        short.pair(1)


# ---- bad bags ----------------------------------------------------------------------------------------------


def test_bad_bags_are_one_clear_error_naming_the_file(tmp_path: Path) -> None:
    m = msgs("mcap")
    full = rgbd_streams(m)
    cases: list[tuple[str, list[Any], type[Exception], str, str]] = [
        ("nodepth", [full[0], full[2]], DepthDatasetError, "no depth topic", ""),
        ("nocolour", [full[1], full[2]], DepthDatasetError, "no colour topic", ""),
        ("noinfo", full[:2], DepthInputError,
         "the bag has no sensor_msgs/CameraInfo topic; give the camera as intrinsics=fx,fy,cx,cy or calib=FILE", ""),
        ("wronginfo", rgbd_streams(m, info_size=(640, 48)), DepthInputError, "image is 64x48 but .* is for 640x48",
         ""),
        ("named", full, DepthInputError, rf"depth={COLOUR}: {COLOUR} \(Image, rgb8\) is not a depth image",
         f",depth={COLOUR}"),
        ("missing", full, DepthInputError, "depth=/nope: the bag has no image topic '/nope'", ",depth=/nope"),
    ]
    grey = [(s, m.raw_image(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, np.zeros((H, W), np.uint8),
                            "8UC1")) for s, msg in full[1][2]]
    cases.append(("depth8", [full[0], (DEPTH, "sensor_msgs/msg/Image", grey), full[2]], DepthInputError,
                  rf"depth topic {DEPTH} \(Image, 8UC1\) has an encoding that is not read", ""))
    for name, streams, error, match, options in cases:
        bag = write_bag(tmp_path / name, "mcap", streams)
        with pytest.raises(error, match=match) as err:
            open_source(f"bag:{bag}{options}")
        assert str(bag) in str(err.value), (name, str(err.value))
    assert len(open_source(f"bag:{tmp_path / 'noinfo'},intrinsics=60,60,31.5,23.5")) == 3
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(DepthDatasetError, match=r"junk.bag: nothing could be read or salvaged"):
        open_source(f"bag:{junk}")
    with pytest.raises(DepthDatasetError, match=r"gone.mcap: no such file or folder"):
        open_source(f"bag:{tmp_path / 'gone.mcap'}")
    assert open_source(str(rgbd_bag(tmp_path / "plain", "ros1"))).kind == "bag"  # detected from the file


# ---- the command, as a process -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.manual_seed(0)
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    return save_atomic(generator_checkpoint(gen, {"seed": 0}, half=True), tmp_path_factory.mktemp("ckpt") / "g.pt")


def _uav_oa(*args: str) -> subprocess.CompletedProcess[str]:
    script = Path(sys.executable).with_name("uav-oa")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "uav_oa.cli"]
    return subprocess.run([*command, *args], capture_output=True, text=True, timeout=300)


def test_depth_evaluate_real_bag_as_a_process(ckpt: Path, tmp_path: Path) -> None:
    ros2 = rgbd_bag(tmp_path / "realsense", "mcap")
    ros1 = rgbd_bag(tmp_path / "oak", "ros1", colour="jpeg", depth="cd32", colour_topic=COLOUR + "/compressed",
                    depth_topic=DEPTH + "/compressedDepth")
    out = tmp_path / "out"
    proc = _uav_oa("depth", "evaluate", "--real", f"bag:{ros2}", f"bag:{ros1}", "--checkpoint", str(ckpt),
                   "--out", str(out), "--json", "--threads", "1")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["pairs"] == 6 and list(result["sources"]) == ["realsense", "oak.bag"]
    assert result["all"]["constant"]["delta1"] == 1.0  # one depth per image: the constant is exact
    assert f"fx=60 fy=61 cx=31.5 cy=23.5 ({ros2} {INFO})" in proc.stderr  # the camera of the bag's CameraInfo
    assert (out / "real_samples.png").is_file()
    bad = write_bag(tmp_path / "noinfo", "mcap", rgbd_streams(msgs("mcap"), info=False))
    proc = _uav_oa("depth", "evaluate", "--real", f"bag:{bad}", "--checkpoint", str(ckpt), "--out", str(out))
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("uav-oa: error: "), proc.stderr
    assert str(bad) in lines[0] and "no sensor_msgs/CameraInfo topic" in lines[0]
