"""``pairs:DIR``: ``NAME.rgb.png`` beside ``NAME.depth.png`` (16-bit, millimetres unless ``scale=``)."""

from __future__ import annotations

from pathlib import Path

from models.depth.errors import DepthDatasetError
from models.depth.real.source import FileSource, PairFiles, SourceKind, SourceOptions

RGB_SUFFIX, DEPTH_SUFFIX = ".rgb.png", ".depth.png"
DEFAULT_SCALE = 1000.0


def _names(root: Path, suffix: str) -> set[str]:
    return {p.name[: -len(suffix)] for p in root.iterdir() if p.name.endswith(suffix) and p.is_file()}


def looks_like_pairs(root: Path) -> bool:
    """At least one ``*.rgb.png``."""
    return any(p.name.endswith(RGB_SUFFIX) for p in root.iterdir())


def pairs_files(root: Path) -> list[PairFiles]:
    """The pairs of a folder, sorted by name; a colour or depth file without its partner is an error."""
    rgb, depth = _names(root, RGB_SUFFIX), _names(root, DEPTH_SUFFIX)
    for name in sorted(rgb ^ depth):
        have, want = (RGB_SUFFIX, DEPTH_SUFFIX) if name in rgb else (DEPTH_SUFFIX, RGB_SUFFIX)
        raise DepthDatasetError(f"{root / (name + have)}: has no {name + want} beside it")
    if not rgb:
        raise DepthDatasetError(f"{root}: no NAME{RGB_SUFFIX} + NAME{DEPTH_SUFFIX} pairs")
    return [PairFiles(n, root / (n + RGB_SUFFIX), root / (n + DEPTH_SUFFIX)) for n in sorted(rgb)]


def open_pairs(root: Path, opts: SourceOptions) -> FileSource:
    """The ``pairs`` kind's opener."""
    return FileSource("pairs", root, opts, pairs_files(root))


PAIRS = SourceKind("pairs", "NAME.rgb.png + NAME.depth.png (16-bit mm)", (), DEFAULT_SCALE, looks_like_pairs,
                   open_pairs)
