"""``NAME=PATH`` option values (``--checkpoint darqn=runs/x.pt``), read the same way by every command."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def parse_named_paths(items: Iterable[str], option: str = "--checkpoint") -> dict[str, Path]:
    """``{NAME: Path(PATH)}`` of ``NAME=PATH`` items; ValueError naming ``option`` and the item that is not one."""
    named: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or not path:
            raise ValueError(f"{option} takes NAME=PATH, got {item!r}")
        named[name] = Path(path)
    return named


__all__ = ["parse_named_paths"]
