"""What every real RGB-D source gives: pairs of an RGB image, metric depth with a validity mask, and the camera.

A kind of source (:class:`SourceKind`: ``tum``, ``pairs``, ``bag``; :mod:`models.depth.real.kinds` holds
the registry) turns a folder (or a bag file) and its options into a :class:`RealSource`, which reads its
pairs lazily, one at a time, in a fixed order. The options every kind shares are parsed here (:func:`parse_options`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.calib import load_calib
from models.depth.real.camera import Intrinsics, parse_intrinsics
from models.depth.real.depth import DEFAULT_RANGE_M, decode_depth
from models.depth.real.images import check_same_size, read_color, read_depth
from models.depth.real.spec import SourceSpec, parse_floats

COMMON_OPTIONS = ("name", "scale", "intrinsics", "calib", "range")


@dataclass(frozen=True)
class RealPair:
    """One colour image with its depth, on the colour image's pixel grid."""

    name: str
    """The pair within its source (e.g. the colour file's path relative to the folder)."""
    rgb: npt.NDArray[np.uint8]
    """(H, W, 3) uint8 RGB."""
    depth_m: npt.NDArray[np.float32]
    """(H, W) float32 planar depth in metres, NaN where masked."""
    valid: npt.NDArray[np.bool_]
    """(H, W) True where the sensor measured a depth within its range."""
    intrinsics: Intrinsics


@dataclass(frozen=True)
class SourceOptions:
    """The options every kind accepts (``name=``, ``scale=``, ``intrinsics=`` or ``calib=``, ``range=``)."""

    name: str
    units_per_m: float
    intrinsics: Intrinsics | None
    """None only where the kind records its own camera (a bag's CameraInfo) and neither option was given."""
    range_m: tuple[float, float] = DEFAULT_RANGE_M
    extra: tuple[tuple[str, str], ...] = ()
    """A kind's own options, still as text."""

    def get(self, key: str) -> str | None:
        """A kind's own option, or None."""
        return dict(self.extra).get(key)


def parse_options(spec: SourceSpec, kind: str, allowed: Sequence[str], default_scale: float,
                  camera_in_source: bool = False) -> SourceOptions:
    """Check and parse ``spec``'s options for ``kind`` (which accepts ``allowed`` besides the common ones);
    ``camera_in_source``: the kind reads its camera from the data, so intrinsics=/calib= may be left out."""
    where = f"source {spec.text!r}"
    known = (*COMMON_OPTIONS, *allowed)
    for key in spec.options:
        if key not in known:
            raise DepthInputError(f"{where}: {kind} sources take no {key}= option (options: {', '.join(known)})")
    o = spec.options
    units = default_scale
    if "scale" in o:
        (units,) = parse_floats(o["scale"], 1, f"{where}: scale=")
        if not (math.isfinite(units) and units > 0):
            raise DepthInputError(f"{where}: scale= (depth units per metre) must be > 0, got {o['scale']!r}")
    if ("intrinsics" in o) == ("calib" in o) and ("calib" in o or not camera_in_source):
        raise DepthInputError(f"{where}: give the camera as intrinsics=fx,fy,cx,cy or calib=FILE "
                              f"({'not both' if 'calib' in o else 'neither was given'})")
    intr: Intrinsics | None = None
    if "intrinsics" in o:
        intr = parse_intrinsics(o["intrinsics"], f"{where}: ")
    elif "calib" in o:
        intr = load_calib(o["calib"])
    range_m = DEFAULT_RANGE_M
    if "range" in o:
        lo, hi = parse_floats(o["range"], 2, f"{where}: range=MIN,MAX")
        if not 0 <= lo < hi:
            raise DepthInputError(f"{where}: range= must satisfy 0 <= MIN < MAX (metres), got {o['range']!r}")
        range_m = (lo, hi)
    name = o.get("name") or Path(spec.path).resolve().name or spec.path
    extra = tuple((k, v) for k, v in o.items() if k in allowed)
    return SourceOptions(name, units, intr, range_m, extra)


class RealSource(ABC):
    """A sequence of :class:`RealPair` (read lazily, in a fixed order)."""

    kind: str
    root: Path
    options: SourceOptions
    listing: Path | None = None
    """The file that lists the pairs and their stamps (TUM's), named in errors about them."""

    @property
    def name(self) -> str:
        """The source's name in reports (``name=``, default the folder's name)."""
        return self.options.name

    @property
    def intrinsics(self) -> Intrinsics:
        """The camera of every pair: ``intrinsics=`` or ``calib=`` (a bag source may read its own)."""
        if self.options.intrinsics is None:
            raise DepthInputError(f"{self.kind}:{self.root}: no camera (give intrinsics=fx,fy,cx,cy or calib=FILE)")
        return self.options.intrinsics

    @abstractmethod
    def __len__(self) -> int:
        """Number of pairs."""

    @abstractmethod
    def read(self, index: int) -> RealPair:
        """Pair ``index`` (``0 <= index < len(self)``)."""

    def times(self) -> list[float] | None:
        """Each pair's colour timestamp (s), in the source's order; None where the kind records none (a
        time split needs them: :mod:`models.depth.real.split`)."""
        return None

    def pair_name(self, index: int) -> str:
        """Pair ``index``'s name in messages, without reading it."""
        return str(index)

    def __iter__(self) -> Iterator[RealPair]:
        return (self.read(i) for i in range(len(self)))


@dataclass(frozen=True)
class PairFiles:
    """The two image files of one pair."""

    name: str
    rgb: Path
    depth: Path
    time: float | None = None
    """The colour frame's timestamp (s) where the layout lists one (TUM)."""


class FileSource(RealSource):
    """A source whose pairs are colour and depth image files (``tum``, ``pairs``)."""

    def __init__(self, kind: str, root: Path, options: SourceOptions, files: Sequence[PairFiles],
                 listing: Path | None = None) -> None:
        if not files:
            raise DepthDatasetError(f"{kind}:{root}: no pairs")
        self.kind, self.root, self.options, self.files, self.listing = kind, root, options, list(files), listing

    def __len__(self) -> int:
        return len(self.files)

    def times(self) -> list[float] | None:
        stamps = [f.time for f in self.files]
        return None if any(t is None for t in stamps) else [float(t or 0.0) for t in stamps]

    def pair_name(self, index: int) -> str:
        return self.files[index].name

    def read(self, index: int) -> RealPair:
        """Read, check and decode pair ``index``."""
        f = self.files[index]
        rgb = read_color(f.rgb)
        raw = read_depth(f.depth)
        check_same_size(rgb, raw, f.rgb, f.depth)
        self.intrinsics.check_image(rgb.shape[1], rgb.shape[0], str(f.rgb))
        self.intrinsics.check_supported(rgb.shape[1], rgb.shape[0], str(f.rgb))
        depth_m, valid = decode_depth(raw, self.options.units_per_m, self.options.range_m)
        return RealPair(f.name, rgb, depth_m, valid, self.intrinsics)


@dataclass(frozen=True)
class SourceKind:
    """One kind of source, as registered in :data:`models.depth.real.kinds.KINDS`."""

    name: str
    summary: str
    """One line for help texts: the layout it reads."""
    options: tuple[str, ...]
    """Options besides :data:`COMMON_OPTIONS`."""
    default_scale: float
    """Depth units per metre unless ``scale=`` says otherwise."""
    detect: Callable[[Path], bool]
    """Whether a folder (or, with :attr:`files`, a file) looks like this kind (for ``PATH`` without ``KIND:``)."""
    open: Callable[[Path, SourceOptions], RealSource]
    """The folder and its parsed options -> the source (checks the layout, reads no image yet)."""
    files: bool = False
    """``PATH`` may be a file (a bag), not only a folder."""
    camera_in_source: bool = False
    """The data records the camera (a bag's CameraInfo): ``intrinsics=`` / ``calib=`` are optional overrides."""
