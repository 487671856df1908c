"""Which topics of a bag are the colour images, the depth images and the colour camera's CameraInfo (pure).

Found by type and first message, or named (``rgb=``, ``depth=``, ``info=``):

* depth: a ``sensor_msgs/Image`` in 16UC1 (``mono16``) or 32FC1, or a ``CompressedImage`` whose format
  is ``compressedDepth``; a name with ``aligned`` (depth registered to the colour camera, e.g.
  ``/camera/aligned_depth_to_color/image_raw``) wins, then one with ``depth``;
* colour: an Image in an 8-bit colour or grey encoding, or a CompressedImage that is not compressedDepth,
  neither named ``depth``; a name with ``color``, ``colour`` or ``rgb`` wins, then colour over grey;
* at equal names an uncompressed topic wins over its compressed twin (no JPEG loss), then the busier one;
  a tie after that is an error naming the candidates and the option that settles it;
* CameraInfo: the one whose namespace shares most leading parts with the colour topic's
  (``/camera/color/camera_info`` for ``/camera/color/image_raw``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from bags import images as bag_images
from models.depth.errors import DepthDatasetError, DepthInputError

IMAGE, COMPRESSED, CAMERA_INFO = "sensor_msgs/Image", "sensor_msgs/CompressedImage", "sensor_msgs/CameraInfo"
DEPTH_WANTED = "a sensor_msgs/Image in 16UC1 (mm) or 32FC1 (m), or a CompressedImage in compressedDepth"
COLOUR_WANTED = "a sensor_msgs/Image in rgb8, bgr8, rgba8, bgra8 or mono8, or a CompressedImage (JPEG, PNG)"


@dataclass(frozen=True)
class ImageTopic:
    """One image topic of a bag, as its first message shows it."""

    name: str
    msgtype: str
    """:data:`IMAGE` or :data:`COMPRESSED` (ROS 1 spelling)."""
    count: int
    encoding: str | None
    """The first message's ``encoding`` (Image) or ``format`` (CompressedImage); None if it has none."""

    @property
    def compressed(self) -> bool:
        return self.msgtype == COMPRESSED

    def describe(self) -> str:
        return f"{self.name} ({self.msgtype.split('/')[1]}, {self.encoding or 'no message'})"


@dataclass(frozen=True)
class BagTopics:
    """The chosen topics."""

    colour: str
    depth: str
    info: str | None
    """None where the bag has no CameraInfo."""


def depth_encoding_of(t: ImageTopic) -> str | None:
    """16UC1 or 32FC1 where ``t`` carries depth images, else None."""
    return None if t.encoding is None else bag_images.depth_encoding_of(t.encoding, t.compressed)


def is_colour(t: ImageTopic) -> bool:
    """Whether ``t`` carries colour (or grey) images: not a depth topic by name or by format."""
    if t.encoding is None or "depth" in _base(t.name):
        return False
    if t.compressed:
        return "compresseddepth" not in t.encoding.lower()
    return t.encoding.lower() in bag_images.COLOUR_CHANNELS


def _base(name: str) -> str:
    """The lower-case topic without image_transport's suffix (``/compressed``, ``/compressedDepth``), so a
    compressed twin is named like its raw topic."""
    lname = name.lower()
    for suffix in ("/compresseddepth", "/compressed"):
        lname = lname.removesuffix(suffix)
    return lname


def _colour_score(t: ImageTopic) -> tuple[int, ...]:
    lname = _base(t.name)
    named = any(k in lname for k in ("color", "colour", "rgb"))
    grey = not t.compressed and (t.encoding or "").lower() in ("mono8", "8uc1")
    return (2 * named + (not grey), not t.compressed, t.count)


def _depth_score(t: ImageTopic) -> tuple[int, ...]:
    lname = _base(t.name)
    return (2 * ("aligned" in lname) + ("depth" in lname), not t.compressed, t.count)


def _best(cands: Sequence[ImageTopic], score: Callable[[ImageTopic], tuple[int, ...]], what: str, option: str,
          where: str) -> str:
    scored = sorted(cands, key=score, reverse=True)
    top = [t for t in scored if score(t) == score(scored[0])]
    if len(top) > 1:
        raise DepthDatasetError(f"{where}: {len(top)} topics could be the {what} images "
                                f"({', '.join(t.name for t in top)}); name one with {option}=TOPIC")
    return scored[0].name


def _named(name: str, images: Mapping[str, ImageTopic], option: str, where: str) -> ImageTopic:
    if name not in images:
        listed = ", ".join(sorted(images)) or "none"
        raise DepthInputError(f"{where}: {option}={name}: the bag has no image topic {name!r} (image topics: {listed})")
    return images[name]


def choose_depth(images: Mapping[str, ImageTopic], named: str | None, where: str) -> str:
    """The depth topic (``named``: the ``depth=`` option)."""
    if named is not None:
        t = _named(named, images, "depth", where)
        if depth_encoding_of(t) is None:
            raise DepthInputError(f"{where}: depth={named}: {t.describe()} is not a depth image ({DEPTH_WANTED})")
        return named
    cands = [t for t in images.values() if depth_encoding_of(t) is not None]
    if cands:
        return _best(cands, _depth_score, "depth", "depth", where)
    wrong = [t for t in images.values() if "depth" in _base(t.name) and not t.compressed]
    if wrong:
        raise DepthInputError(f"{where}: depth topic {wrong[0].describe()} has an encoding that is not read "
                              f"(depth must be {DEPTH_WANTED})")
    listed = "; ".join(t.describe() for t in images.values()) or "none"
    raise DepthDatasetError(f"{where}: no depth topic ({DEPTH_WANTED}); image topics: {listed}; "
                            "name it with depth=TOPIC")


def choose_colour(images: Mapping[str, ImageTopic], named: str | None, depth: str, where: str) -> str:
    """The colour topic (``named``: the ``rgb=`` option), never the depth topic."""
    if named is not None:
        t = _named(named, images, "rgb", where)
        if named == depth or not is_colour(t):
            raise DepthInputError(f"{where}: rgb={named}: {t.describe()} is not a colour image ({COLOUR_WANTED})")
        return named
    cands = [t for t in images.values() if t.name != depth and is_colour(t)]
    if not cands:
        listed = "; ".join(t.describe() for t in images.values()) or "none"
        raise DepthDatasetError(f"{where}: no colour topic ({COLOUR_WANTED}); image topics: {listed}; "
                                "name it with rgb=TOPIC")
    return _best(cands, _colour_score, "colour", "rgb", where)


def _parts(name: str) -> list[str]:
    return [p for p in name.split("/") if p]


def _shared(a: list[str], b: list[str]) -> int:
    n = 0
    for x, y in zip(a, b, strict=False):
        if x != y:
            break
        n += 1
    return n


def choose_info(infos: Sequence[str], colour: str, named: str | None, where: str) -> str | None:
    """The colour camera's CameraInfo topic (``named``: the ``info=`` option), or None when there is none."""
    if named is not None:
        if named not in infos:
            raise DepthInputError(f"{where}: info={named}: the bag has no sensor_msgs/CameraInfo topic {named!r} "
                                  f"(CameraInfo topics: {', '.join(sorted(infos)) or 'none'})")
        return named
    if not infos:
        return None
    cparts = _parts(colour)
    score = {i: _shared(cparts, _parts(i)[:-1]) for i in infos}
    best = max(score.values())
    top = sorted(i for i in infos if score[i] == best)
    if len(top) > 1:
        raise DepthDatasetError(f"{where}: {len(top)} CameraInfo topics could be the colour camera's "
                                f"({', '.join(top)}); name one with info=TOPIC")
    return top[0]


def choose_topics(images: Mapping[str, ImageTopic], infos: Sequence[str], options: Mapping[str, str | None],
                  where: str) -> BagTopics:
    """Colour, depth and CameraInfo topics of a bag (``options``: ``rgb``, ``depth``, ``info``, each may be None)."""
    depth = choose_depth(images, options.get("depth"), where)
    colour = choose_colour(images, options.get("rgb"), depth, where)
    return BagTopics(colour, depth, choose_info(infos, colour, options.get("info"), where))
