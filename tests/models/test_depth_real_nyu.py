"""`nyu:FILE.mat`: NYU Depth v2's labelled file, built here in its real layout (MATLAB v7.3: HDF5 behind the
512-byte MATLAB header, arrays stored transposed), read back, scored by `uav-oa depth evaluate --real`, and one
clear error per bad file."""

from __future__ import annotations

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.depth.real.kinds import open_source
from models.depth.real.nyu import NYU_INTRINSICS
from uav_oa.cli import main

W, H, N = 640, 480, 3
MATLAB_HEADER = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Dec 21 03:00:00 2026 HDF5 schema 1.00 ."


def colour(k: int) -> np.ndarray:
    """(H, W, 3): red ramps across, green is k, blue ramps down: every axis tells if a transpose is wrong."""
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = np.linspace(0, 255, W).astype(np.uint8)[None, :]
    img[..., 1] = 40 * k
    img[..., 2] = np.linspace(0, 255, H).astype(np.uint8)[:, None]
    return img


def depth(k: int) -> np.ndarray:
    """(H, W) metres: 1 + k plus a ramp across (so rows and columns differ), 0 (no return) in one corner."""
    d = (1.0 + k + np.linspace(0.0, 1.0, W)[None, :] * np.ones((H, 1))).astype(np.float32)
    d[:5, :7] = 0.0
    return d


def write_labelled(path: Path, n: int = N, depth_keys: tuple[str, ...] = ("depths", "rawDepths"),
                   matlab_header: bool = True) -> Path:
    """A labelled file as MATLAB writes it: H x W x 3 x N seen by HDF5 as (N, 3, W, H), H x W x N as (N, W, H)."""
    with h5py.File(path, "w", userblock_size=512) as f:
        f.create_dataset("images", data=np.stack([colour(k).transpose(2, 1, 0) for k in range(n)]))
        for key in depth_keys:
            f.create_dataset(key, data=np.stack([depth(k).T for k in range(n)]))
        f["images"].attrs["MATLAB_class"] = np.bytes_("uint8")
    if matlab_header:
        with path.open("r+b") as f:
            f.write(MATLAB_HEADER.ljust(116) + b"\x00" * (512 - 116))
    return path


def test_pairs_read_back_untransposed_with_their_camera(tmp_path: Path) -> None:
    src = open_source(f"nyu:{write_labelled(tmp_path / 'nyu_depth_v2_labeled.mat')}")
    assert (src.kind, src.name, len(src)) == ("nyu", "nyu_depth_v2_labeled.mat", N)
    assert src.intrinsics == NYU_INTRINSICS and round(src.intrinsics.fov_deg(W, H)[0], 1) == 63.3
    for k, pair in enumerate(src):
        assert pair.name == f"{k:05d}" and pair.rgb.shape == (H, W, 3) and pair.depth_m.shape == (H, W)
        np.testing.assert_array_equal(pair.rgb, colour(k))
        assert not pair.valid[:5, :7].any() and np.isnan(pair.depth_m[:5, :7]).all()  # 0 is masked, never far
        np.testing.assert_allclose(pair.depth_m[5:], depth(k)[5:], rtol=1e-6)
    # detected from the suffix; the raw maps and another camera on request
    raw = open_source(f"{tmp_path / 'nyu_depth_v2_labeled.mat'},depth=rawDepths,intrinsics=520,520,320,240")
    assert (raw.kind, raw.intrinsics.fx) == ("nyu", 520.0)
    assert raw.read(1).valid.sum() == W * H - 35


def test_bad_files_are_one_clear_error(tmp_path: Path) -> None:
    old = tmp_path / "old.mat"
    old.write_bytes(b"MATLAB 5.0 MAT-file, Platform: PCWIN64".ljust(128) + b"\x00" * 512)
    no_depth = write_labelled(tmp_path / "nodepth.mat", depth_keys=())
    good = write_labelled(tmp_path / "good.mat", n=1)
    with h5py.File(tmp_path / "flat.mat", "w") as f:  # no MATLAB header: still HDF5, still read
        f.create_dataset("images", data=np.zeros((2, 3, 64, 48), np.uint8))
        f.create_dataset("depths", data=np.ones((2, 48, 64), np.float32))
    for text, error, message in (
        (f"nyu:{old}", DepthDatasetError, "old.mat: not a MATLAB v7.3 (HDF5) file"),
        (f"nyu:{no_depth}", DepthDatasetError, "nodepth.mat: has no 'depths' array"),
        (f"nyu:{good},depth=labels", DepthInputError, "depth= must be one of depths, rawDepths"),
        (f"nyu:{good},scale=1000", DepthInputError, "scale= does not apply"),
        (f"nyu:{tmp_path / 'flat.mat'}", DepthDatasetError, "'depths' is (2, 48, 64), but 'images'"),
        (f"nyu:{tmp_path / 'missing.mat'}", DepthDatasetError, "no such file or folder"),
    ):
        with pytest.raises(error, match=re.escape(message)):
            open_source(text)
    # a camera that does not fit the images: a 64 x 48 file with NYU's 640 x 480 camera
    with h5py.File(tmp_path / "small.mat", "w") as f:
        f.create_dataset("images", data=np.zeros((1, 3, 64, 48), np.uint8))
        f.create_dataset("depths", data=np.ones((1, 64, 48), np.float32))
    with pytest.raises(DepthInputError, match="image is 64x48 but NYU Depth v2's colour camera is for 640x480"):
        open_source(f"nyu:{tmp_path / 'small.mat'}")


def test_depth_evaluate_scores_a_labelled_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    torch.manual_seed(0)
    gen = UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))
    ckpt = save_atomic(generator_checkpoint(gen, {"seed": 0}, half=True), tmp_path / "g.pt")
    mat = write_labelled(tmp_path / "nyu.mat")
    args = ["depth", "evaluate", "--real", f"nyu:{mat},name=nyu", "--checkpoint", str(ckpt),
            "--out", str(tmp_path / "o"), "--json"]
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["pairs"] == N and list(result["sources"]) == ["nyu"]
    assert 0.0 <= result["sources"]["nyu"]["median_scaled"]["delta1"] <= 1.0
    assert main([*args[:3], f"nyu:{mat},depth=labels", *args[4:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("uav-oa: error: ") and "depth= must be one of" in err[0]
