"""``tum:DIR``: the TUM RGB-D layout.

``DIR/associations.txt`` (``rgb_time rgb_path depth_time depth_path``) when it exists, else
``DIR/rgb.txt`` and ``DIR/depth.txt`` (``time path``) matched by nearest timestamp within
``tolerance=`` seconds (default 0.02, TUM's). Paths are relative to ``DIR``. Depth: 16-bit PNG,
``scale=`` units per metre (default 5000, TUM's Kinect files; 1000 for a RealSense).
"""

from __future__ import annotations

import math
from pathlib import Path

from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.matching import DEFAULT_TOLERANCE_S, match_nearest, parse_associations, parse_list
from models.depth.real.source import FileSource, PairFiles, SourceKind, SourceOptions
from models.depth.real.spec import parse_floats

ASSOCIATIONS = "associations.txt"
RGB_LIST, DEPTH_LIST = "rgb.txt", "depth.txt"
DEFAULT_SCALE = 5000.0


def looks_like_tum(root: Path) -> bool:
    """An associations file, or both list files."""
    return (root / ASSOCIATIONS).is_file() or ((root / RGB_LIST).is_file() and (root / DEPTH_LIST).is_file())


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise DepthDatasetError(f"{path}: unreadable: {err}") from err


def _tolerance(opts: SourceOptions) -> float:
    text = opts.get("tolerance")
    if text is None:
        return DEFAULT_TOLERANCE_S
    (tol,) = parse_floats(text, 1, "tolerance=")
    if not (math.isfinite(tol) and tol >= 0):
        raise DepthInputError(f"tolerance= must be >= 0 seconds, got {text!r}")
    return tol


def tum_files(root: Path, tolerance_s: float = DEFAULT_TOLERANCE_S) -> list[PairFiles]:
    """The pairs of a TUM folder, every file checked to exist."""
    assoc = root / ASSOCIATIONS
    if assoc.is_file():
        rows = parse_associations(_read_text(assoc), str(assoc))
        if not rows:
            raise DepthDatasetError(f"{assoc}: lists no pairs")
        listed = [(c.path, d.path, str(assoc), c.time) for c, d in rows]
    elif (root / RGB_LIST).is_file() and (root / DEPTH_LIST).is_file():
        rgb = parse_list(_read_text(root / RGB_LIST), str(root / RGB_LIST))
        depth = parse_list(_read_text(root / DEPTH_LIST), str(root / DEPTH_LIST))
        matches = match_nearest([f.time for f in rgb], [f.time for f in depth], tolerance_s)
        if not matches:
            raise DepthDatasetError(f"{root}: no colour frame of {RGB_LIST} ({len(rgb)}) has a depth frame of "
                                    f"{DEPTH_LIST} ({len(depth)}) within {tolerance_s:g} s (tolerance=)")
        listed = [(rgb[i].path, depth[j].path, f"{root / RGB_LIST} / {DEPTH_LIST}", rgb[i].time) for i, j in matches]
    else:
        raise DepthDatasetError(f"{root}: no {ASSOCIATIONS}, nor {RGB_LIST} and {DEPTH_LIST} (the TUM RGB-D layout)")
    files = []
    for rgb_rel, depth_rel, lister, time in listed:
        for rel in (rgb_rel, depth_rel):
            if not (root / rel).is_file():
                raise DepthDatasetError(f"{root / rel}: listed in {lister} but does not exist")
        files.append(PairFiles(rgb_rel, root / rgb_rel, root / depth_rel, time))
    return files


def open_tum(root: Path, opts: SourceOptions) -> FileSource:
    """The ``tum`` kind's opener."""
    listing = root / ASSOCIATIONS if (root / ASSOCIATIONS).is_file() else root / RGB_LIST
    return FileSource("tum", root, opts, tum_files(root, _tolerance(opts)), listing)


TUM = SourceKind("tum", "TUM RGB-D: associations.txt, or rgb.txt + depth.txt matched by timestamp",
                 ("tolerance",), DEFAULT_SCALE, looks_like_tum, open_tum)
