"""``nyu:FILE.mat``: NYU Depth v2's labelled set (Silberman et al., ECCV 2012), 1,449 aligned Kinect pairs.

The file is MATLAB v7.3, which is HDF5 behind a 512-byte header, read with h5py (the ``nyu`` extra:
``pip install "uav-oa[nyu]"``; the flight install does not need it). MATLAB stores arrays column-major, so
HDF5 shows them transposed: ``images`` is ``(N, 3, W, H)`` uint8 and ``depths`` ``(N, W, H)`` metres; pair
``i`` is ``images[i].transpose(2, 1, 0)`` and ``depths[i].T``. ``depths`` are the set's in-painted maps;
``depth=rawDepths`` reads the projected sensor depth instead, whose 0 (no return) is masked.

The camera is the set's colour camera as its toolbox calibrates it (``camera_params.m``: fx 518.858,
fy 519.470, cx 325.582, cy 253.736, 640x480), without distortion: the labelled images are already
undistorted. ``intrinsics=`` or ``calib=`` override it. The set has no timestamps, so a split is by order
(``--split order:F``) or by whole file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.camera import Intrinsics
from models.depth.real.depth import mask_metres
from models.depth.real.source import RealPair, RealSource, SourceKind, SourceOptions

SUFFIX = ".mat"
HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
"""At offset 0, 512, 1024, ... of an HDF5 file (a MATLAB v7.3 file puts it at 512, after its text header)."""
DEPTH_DATASETS = ("depths", "rawDepths")
NYU_INTRINSICS = Intrinsics(518.85790117450188, 519.46961112127485, 325.58244941119034, 253.73616633400465,
                            size=(640, 480), origin="NYU Depth v2's colour camera")


def looks_like_nyu(root: Path) -> bool:
    """A ``.mat`` file."""
    return root.is_file() and root.suffix.lower() == SUFFIX


def _is_hdf5(path: Path) -> bool:
    with path.open("rb") as f:
        head = f.read(2048 + len(HDF5_SIGNATURE))
    return any(head[o:o + len(HDF5_SIGNATURE)] == HDF5_SIGNATURE for o in (0, 512, 1024, 2048))


def _h5py() -> Any:
    try:
        import h5py  # an extra: only nyu sources need it
    except ImportError as err:
        raise DepthInputError('nyu: sources need h5py, which the flight install leaves out: '
                              'pip install "uav-oa[nyu]"') from err
    return h5py


class NyuSource(RealSource):
    """The pairs of one labelled ``.mat`` file, read one at a time (the file stays open while read)."""

    def __init__(self, root: Path, options: SourceOptions, depth_key: str, count: int,
                 size: tuple[int, int]) -> None:
        self.kind, self.root, self.options = "nyu", root, options
        self.depth_key, self.count, self.size = depth_key, count, size
        self._file: Any = None

    @property
    def intrinsics(self) -> Intrinsics:
        return self.options.intrinsics if self.options.intrinsics is not None else NYU_INTRINSICS

    def __len__(self) -> int:
        return self.count

    def pair_name(self, index: int) -> str:
        return f"{index:05d}"

    def _open(self) -> Any:
        if self._file is None:
            self._file = _h5py().File(self.root, "r")
        return self._file

    def __getstate__(self) -> dict[str, Any]:
        """Picklable (a Ray task gets the source): the open file stays behind."""
        return {**self.__dict__, "_file": None}

    def close(self) -> None:
        """Close the file (reading again reopens it)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def read(self, index: int) -> RealPair:
        """Pair ``index``: the colour image and its depth, masked outside ``range=``."""
        if not 0 <= index < self.count:
            raise IndexError(f"{self.root}: pair {index} of {self.count}")
        f = self._open()
        rgb = np.ascontiguousarray(np.asarray(f["images"][index]).transpose(2, 1, 0), dtype=np.uint8)
        depth_m, valid = mask_metres(np.asarray(f[self.depth_key][index]).T, self.options.range_m)
        if index == self.count - 1:
            self.close()
        return RealPair(self.pair_name(index), rgb, np.ascontiguousarray(depth_m), np.ascontiguousarray(valid),
                        self.intrinsics)


def _shape_of(f: Any, key: str, root: Path) -> tuple[int, ...]:
    if key not in f:
        raise DepthDatasetError(f"{root}: has no {key!r} array (NYU's labelled file holds images, depths, rawDepths; "
                                f"this one holds {', '.join(sorted(f.keys())) or 'nothing'})")
    return tuple(int(n) for n in f[key].shape)


def open_nyu(root: Path, opts: SourceOptions) -> NyuSource:
    """The ``nyu`` kind's opener: checks the file's arrays, shapes and camera; reads no image yet."""
    depth_key = opts.get("depth") or DEPTH_DATASETS[0]
    if depth_key not in DEPTH_DATASETS:
        raise DepthInputError(f"{root}: depth= must be one of {', '.join(DEPTH_DATASETS)}, got {depth_key!r}")
    if opts.units_per_m != 1.0:
        raise DepthInputError(f"{root}: NYU's depths are metres already; scale= does not apply to nyu sources")
    if not _is_hdf5(root):
        raise DepthDatasetError(f"{root}: not a MATLAB v7.3 (HDF5) file; NYU's labelled set is one "
                                "(an older .mat must be saved again with -v7.3)")
    h5py = _h5py()
    try:
        with h5py.File(root, "r") as f:
            images = _shape_of(f, "images", root)
            depths = _shape_of(f, depth_key, root)
    except OSError as err:
        raise DepthDatasetError(f"{root}: cannot be read as HDF5 ({err})") from err
    if len(images) != 4 or images[1] != 3:
        raise DepthDatasetError(f"{root}: 'images' is {images}, not (N, 3, W, H) as MATLAB's H x W x 3 x N is stored")
    n, _, w, h = images
    if depths != (n, w, h):
        raise DepthDatasetError(f"{root}: {depth_key!r} is {depths}, but 'images' {images} needs {(n, w, h)}")
    if n == 0:
        raise DepthDatasetError(f"{root}: holds no pairs")
    source = NyuSource(root, opts, depth_key, n, (w, h))
    source.intrinsics.check_image(w, h, str(root))
    source.intrinsics.check_supported(w, h, str(root))
    return source


NYU = SourceKind("nyu", "NYU Depth v2's labelled .mat (MATLAB v7.3 / HDF5; needs the nyu extra)", ("depth",), 1.0,
                 looks_like_nyu, open_nyu, files=True, camera_in_source=True)
