"""The registry of source kinds, and opening a source from its text (``[KIND:]PATH[,KEY=VALUE]...``).

A new kind is a :class:`~models.depth.real.source.SourceKind` in its own module,
added to :data:`KINDS`; its reader yields :class:`~models.depth.real.source.RealPair` like the others.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.bag import BAG
from models.depth.real.nyu import NYU
from models.depth.real.pairs import PAIRS
from models.depth.real.source import RealSource, SourceKind, parse_options
from models.depth.real.spec import SourceSpec, parse_source
from models.depth.real.tum import TUM

KINDS: dict[str, SourceKind] = {k.name: k for k in (TUM, PAIRS, BAG, NYU)}


def detect_kind(root: Path, kinds: dict[str, SourceKind] | None = None) -> SourceKind:
    """The one kind whose layout ``root`` has."""
    registry = KINDS if kinds is None else kinds
    found = [k for k in registry.values() if (k.files or root.is_dir()) and k.detect(root)]
    if len(found) == 1:
        return found[0]
    if not found:
        raise DepthDatasetError(f"{root}: cannot tell the kind of source: the folder has no known layout "
                                f"({'; '.join(f'{k.name}: {k.summary}' for k in registry.values())})")
    raise DepthDatasetError(f"{root}: ambiguous, it looks like {' and '.join(k.name for k in found)}; "
                            f"name the kind: {' or '.join(f'{k.name}:{root}' for k in found)}")


def open_spec(spec: SourceSpec) -> RealSource:
    """The source ``spec`` names (the folder's layout checked; no image read yet)."""
    root = Path(spec.path)
    named = KINDS[spec.kind] if spec.kind is not None else None
    files = named.files if named is not None else any(k.files for k in KINDS.values())
    if not (root.is_dir() or (files and root.is_file())):
        what = "no such file or folder" if files else "no such folder"
        raise DepthDatasetError(f"{root}: {what} (source {spec.text!r})")
    kind = named if named is not None else detect_kind(root)
    options = parse_options(spec, kind.name, kind.options, kind.default_scale, kind.camera_in_source)
    return kind.open(root, options)


def open_source(text: str) -> RealSource:
    """``[KIND:]PATH[,KEY=VALUE]...`` -> its source."""
    return open_spec(parse_source(text, KINDS))


def open_sources(texts: Sequence[str]) -> list[RealSource]:
    """Every source, opened before any is read; two with the same name are an error (reports key on it)."""
    if not texts:
        raise DepthInputError("no real sources given")
    sources = [open_source(t) for t in texts]
    seen: dict[str, str] = {}
    for text, src in zip(texts, sources, strict=True):
        if src.name in seen:
            raise DepthInputError(f"sources {seen[src.name]!r} and {text!r} are both named {src.name!r}; "
                                  "give one a name= option")
        seen[src.name] = text
    return sources
