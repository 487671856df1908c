"""The text of a real RGB-D source, ``[KIND:]PATH[,KEY=VALUE]...``, split into its parts (no file access).

A user types it on the command line, e.g. ``tum:data/office,scale=1000,intrinsics=615,615,320,240``.
A value may hold commas (``intrinsics=fx,fy,cx,cy``): the options are split only before ``,KEY=``, so a
path may hold commas too, but not ``,KEY=``. ``KIND:`` may be left out where the folder's layout tells
the kind (:func:`models.depth.real.kinds.open_source`).
"""

from __future__ import annotations

import re
from collections.abc import Collection
from dataclasses import dataclass, field

from models.depth.errors import DepthInputError

_OPTION_START = re.compile(r",(?=[A-Za-z_][A-Za-z0-9_]*=)")
_KIND_PREFIX = re.compile(r"^([A-Za-z][A-Za-z0-9_]+):(.*)$", re.DOTALL)


@dataclass(frozen=True)
class SourceSpec:
    """One parsed source: its kind (None: to be detected), path and raw option strings."""

    text: str
    kind: str | None
    path: str
    options: dict[str, str] = field(default_factory=dict)


def parse_source(text: str, kinds: Collection[str]) -> SourceSpec:
    """Split ``[KIND:]PATH[,KEY=VALUE]...``; ``kinds`` are the known kind names.

    A prefix ``X:`` that is not a known kind is an error rather than part of the path, so a mistyped
    kind (``tmu:DIR``) is not read as a folder named ``tmu:DIR``; one-letter prefixes (``C:``) stay paths.
    """
    head, *rest = _OPTION_START.split(text)
    kind: str | None = None
    m = _KIND_PREFIX.match(head)
    if m:
        if m.group(1) not in kinds:
            raise DepthInputError(f"source {text!r}: unknown kind {m.group(1)!r}; kinds: {', '.join(sorted(kinds))} "
                                  "(or leave KIND: out to detect it from the folder)")
        kind, head = m.group(1), m.group(2)
    if not head:
        raise DepthInputError(f"source {text!r}: no path (expected [KIND:]PATH[,KEY=VALUE]...)")
    options: dict[str, str] = {}
    for item in rest:
        key, _, value = item.partition("=")
        if key in options:
            raise DepthInputError(f"source {text!r}: option {key}= given twice")
        if not value:
            raise DepthInputError(f"source {text!r}: option {key}= has no value")
        options[key] = value
    return SourceSpec(text, kind, head, options)


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """``count`` comma-separated numbers, e.g. ``615,615,320,240``; ``what`` names them in the error."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != count or len(parts) != count:
        raise DepthInputError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    return values
