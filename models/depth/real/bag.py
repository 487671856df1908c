"""``bag:PATH``: colour and depth images recorded in a ROS 1 or ROS 2 bag (a RealSense or OAK-D on the drone).

``PATH`` is what :mod:`bags.reader` opens: a ROS 1 ``.bag``, a ROS 2 bag folder, or one ``.mcap`` /
``.db3`` file (damaged ones salvaged). Topics are found by type (:mod:`~models.depth.real.bag_topics`)
or named: ``rgb=``, ``depth=``, ``info=`` (the CameraInfo). Each colour frame is paired with the depth
frame nearest in ``header.stamp`` (the log time where a message has no stamp), one to one, within
``tolerance=`` seconds (default 0.02). The camera is the colour topic's CameraInfo unless
``intrinsics=`` or ``calib=`` is given; decoding and units: :mod:`~models.depth.real.bag_frames`.

Opening reads the bag once (stamps, first frames, CameraInfo: every layout error before any pair is
read); the pairs are then read in one more pass (:mod:`~models.depth.real.bag_stream`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bags.errors import BagError
from bags.images import stamp_ns
from bags.kinds import normalize_type
from bags.reader import Bag, read_bag
from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.bag_frames import camera_info_intrinsics, check_same_size, colour_array, depth_arrays
from models.depth.real.bag_stream import Messages, PairStream
from models.depth.real.bag_topics import CAMERA_INFO, COMPRESSED, IMAGE, BagTopics, ImageTopic, choose_topics
from models.depth.real.camera import Intrinsics
from models.depth.real.matching import DEFAULT_TOLERANCE_S, match_nearest
from models.depth.real.source import RealPair, RealSource, SourceKind, SourceOptions
from models.depth.real.spec import parse_floats

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
DEFAULT_SCALE = 1000.0
"""16UC1 depth in millimetres, as ROS drivers write it."""


def looks_like_bag(root: Path) -> bool:
    """A ``.bag`` / ``.mcap`` / ``.db3`` file, or a ROS 2 bag folder (``metadata.yaml``)."""
    if root.is_file():
        return root.suffix in BAG_SUFFIXES
    return (root / "metadata.yaml").is_file()


@dataclass(frozen=True)
class BagLayout:
    """What opening a bag found: the topics, the matched pairs and the camera."""

    topics: BagTopics
    pairs: list[tuple[int, int]]
    """(colour message, depth message) ordinals, sorted by colour."""
    names: list[str]
    """Each pair's colour stamp in seconds, its name in reports."""
    intrinsics: Intrinsics
    salvaged: bool
    """The bag was read from salvaged copies (it is damaged); the pairs are read from them again."""
    skipped: list[str]
    """What the reader skipped or assumed (:attr:`bags.reader.Bag.skipped`)."""


def _tolerance(opts: SourceOptions) -> float:
    text = opts.get("tolerance")
    if text is None:
        return DEFAULT_TOLERANCE_S
    (tol,) = parse_floats(text, 1, "tolerance=")
    if not (math.isfinite(tol) and tol >= 0):
        raise DepthInputError(f"tolerance= must be >= 0 seconds, got {text!r}")
    return tol


def _image_topics(bag: Bag) -> tuple[dict[str, ImageTopic], list[str]]:
    """Every image topic with its first message's encoding or format, and the CameraInfo topics."""
    unread = bag.undefined_topics()
    counts = bag.topic_counts()
    images: dict[str, ImageTopic] = {}
    infos: list[str] = []
    for name, msgtype in sorted(bag.topic_types().items()):
        t = normalize_type(msgtype)
        if name in unread:
            continue
        if t == CAMERA_INFO:
            infos.append(name)
        elif t in (IMAGE, COMPRESSED):
            first = bag.first_message(name)
            enc = None if first is None else str(first.format if t == COMPRESSED else first.encoding)
            images[name] = ImageTopic(name, t, counts.get(name, 0), enc)
    return images, infos


def _scan(bag: Bag, root: Path, opts: SourceOptions) -> BagLayout:
    where = str(root)
    images, infos = _image_topics(bag)
    topics = choose_topics(images, infos, {k: opts.get(k) for k in ("rgb", "depth", "info")}, where)
    stamps: dict[str, list[int]] = {topics.colour: [], topics.depth: []}
    first: dict[str, Any] = {}
    for topic, ts, msg in bag.messages_of(tuple(stamps)):
        stamps[topic].append(stamp_ns(msg) or ts)
        first.setdefault(topic, msg)
    colour, depth = stamps[topics.colour], stamps[topics.depth]
    if not colour or not depth:
        empty = topics.colour if not colour else topics.depth
        raise DepthDatasetError(f"{where}: topic {empty} holds no message that can be read")
    rgb = colour_array(first[topics.colour], f"{where} {topics.colour}")
    depth_m, _ = depth_arrays(first[topics.depth], opts.units_per_m, opts.range_m, f"{where} {topics.depth}")
    check_same_size(rgb, depth_m, topics.colour, topics.depth, where)
    intr = _intrinsics(bag, topics, opts, where)
    intr.check_image(rgb.shape[1], rgb.shape[0], f"{where} {topics.colour}")
    intr.check_supported(rgb.shape[1], rgb.shape[0], f"{where} {topics.colour}")
    t0 = min(colour[0], depth[0])
    tol = _tolerance(opts)
    pairs = match_nearest([(s - t0) * 1e-9 for s in colour], [(s - t0) * 1e-9 for s in depth], tol)
    if not pairs:
        raise DepthDatasetError(f"{where}: no colour frame of {topics.colour} ({len(colour)}) has a depth frame of "
                                f"{topics.depth} ({len(depth)}) within {tol:g} s of its stamp (tolerance=)")
    names = [f"{colour[i] * 1e-9:.6f}" for i, _ in pairs]
    return BagLayout(topics, pairs, names, intr, bag.salvage_all, bag.finish())


def _intrinsics(bag: Bag, topics: BagTopics, opts: SourceOptions, where: str) -> Intrinsics:
    if opts.intrinsics is not None:
        return opts.intrinsics
    if topics.info is None:
        raise DepthInputError(f"{where}: the bag has no sensor_msgs/CameraInfo topic; give the camera as "
                              "intrinsics=fx,fy,cx,cy or calib=FILE")
    info = bag.first_message(topics.info)
    if info is None:
        raise DepthDatasetError(f"{where}: CameraInfo topic {topics.info} holds no message that can be read; "
                                "give intrinsics= or calib=")
    return camera_info_intrinsics(info, "rect" in topics.colour.lower(), f"{where} {topics.info}")


class BagSource(RealSource):
    """The pairs of one bag, read in order in one pass."""

    def __init__(self, root: Path, options: SourceOptions, layout: BagLayout) -> None:
        self.kind, self.root, self.options, self.layout = "bag", root, options, layout
        t = layout.topics
        self.stream = PairStream(self._messages, t.colour, t.depth, layout.pairs, str(root))

    @property
    def intrinsics(self) -> Intrinsics:
        return self.layout.intrinsics

    def _messages(self) -> Messages:
        return _messages(self.root, self.layout)

    def __len__(self) -> int:
        return len(self.layout.pairs)

    def times(self) -> list[float] | None:
        return [float(n) for n in self.layout.names]  # the colour stamps, in seconds

    def pair_name(self, index: int) -> str:
        return self.layout.names[index]

    def read(self, index: int) -> RealPair:
        """Pair ``index``: decoded, checked and masked."""
        t = self.layout.topics
        name = self.layout.names[index]
        try:
            colour_msg, depth_msg = self.stream.pair(index)
        except BagError as err:
            raise DepthDatasetError(str(err)) from err
        where = f"{self.root} at {name} s"
        rgb = colour_array(colour_msg, f"{where}: {t.colour}")
        depth_m, valid = depth_arrays(depth_msg, self.options.units_per_m, self.options.range_m, f"{where}: {t.depth}")
        check_same_size(rgb, depth_m, t.colour, t.depth, where)
        if index == len(self) - 1:
            self.stream.close()  # the last pair: the bag need not stay open
        return RealPair(name, rgb, depth_m, valid, self.intrinsics)


def _messages(root: Path, layout: BagLayout) -> Iterator[tuple[str, int, Any]]:
    """One pass over the colour and depth topics (the bag stays open until the pass ends or is closed)."""
    t = layout.topics
    with Bag([root], salvage_all=layout.salvaged) as bag:
        yield from bag.messages_of((t.colour, t.depth))


def open_bag(root: Path, opts: SourceOptions) -> BagSource:
    """The ``bag`` kind's opener: one pass to find the topics, stamps and camera."""
    try:
        layout: BagLayout = read_bag([root], lambda bag: _scan(bag, root, opts))
    except BagError as err:
        raise DepthDatasetError(str(err)) from err
    return BagSource(root, opts, layout)


BAG = SourceKind("bag", "a ROS 1 .bag, ROS 2 bag folder or .mcap/.db3 file with colour and depth images",
                 ("rgb", "depth", "info", "tolerance"), DEFAULT_SCALE, looks_like_bag, open_bag,
                 files=True, camera_in_source=True)
