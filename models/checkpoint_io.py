"""Reading ``.pt`` files: ``torch.load(..., weights_only=True)`` with one short error for a file that is
not ours.

Every checkpoint of this package is a dict of tensors and primitives, so it loads with
``weights_only=True``, which never runs code from the file. A file that is not one (random bytes, a
pickle whose objects would run code, a damaged archive) makes PyTorch raise a message of several lines that
suggests ``weights_only=False`` (which would run that code) and filing a PyTorch issue. Here such a file
gives one line saying what it is and that it was not loaded; PyTorch's own error is kept as the cause
(``raise ... from``) for ``uav-oa --verbose``.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Collection
from pathlib import Path
from typing import Any

import torch

_ZIP_MAGIC = b"PK\x03\x04"
"""``torch.save`` writes a zip archive."""
_PICKLE_PROTO = 0x80
"""The first byte of a pickle of protocol 2 or later."""
_GLOBAL = re.compile(r"(?:unsupported GLOBAL|Unsupported global: GLOBAL) ([\w.]+)")
"""How PyTorch names the importable (code) a weights-only load refused."""


def _head(path: Path) -> bytes:
    try:
        with path.open("rb") as fh:
            return fh.read(4)
    except OSError:
        return b""


def _reason(path: Path, err: BaseException) -> str:
    """A few words on why ``err`` came from loading ``path``: what the file is instead of a checkpoint."""
    head = _head(path)
    refused = _GLOBAL.search(str(err))
    if refused is not None:
        what = "a pickle" if head[:1] == bytes([_PICKLE_PROTO]) else "a PyTorch file"
        return f"{what} that would run code: {refused.group(1).rstrip('.')}"
    if not head:
        return "an empty file"
    if head == _ZIP_MAGIC:
        return "a damaged or truncated PyTorch file"
    if head[:1] == bytes([_PICKLE_PROTO]):
        return "a Python pickle, not a PyTorch file"
    return "not a PyTorch file"


def _found(data: object) -> str:
    """What a loaded file holds, in a few words (for a file that is not one of ours)."""
    if isinstance(data, dict):
        keys = sorted(map(str, data))
        shown = ", ".join(keys[:6]) + (", ..." if len(keys) > 6 else "")
        tag = data.get("format")
        return f"format {tag!r}" if tag is not None else f"a dict without a format tag, keys: {shown or 'none'}"
    return f"a {type(data).__name__}"


def load_file(
    path: str | os.PathLike[str], error: type[Exception], formats: Collection[str] | None = None, what: str = ""
) -> Any:
    """``torch.load(path, weights_only=True)`` on the CPU; with ``formats``, the result must be a dict whose
    ``format`` is one of them.

    Raises:
        FileNotFoundError: no such file (callers say what was expected there).
        error: anything else, with one line ``<path>: not a uav-oa <what >checkpoint (<reason>); it was not
            loaded`` (or ``cannot read the file``); PyTorch's error, if any, is its ``__cause__``.
    """
    p = Path(path)
    kind = f"uav-oa {what} checkpoint" if what else "uav-oa checkpoint"
    try:
        with warnings.catch_warnings():  # PyTorch warns about pickle protocols on stderr before it fails
            warnings.simplefilter("ignore")
            data = torch.load(p, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except OSError as err:
        raise error(f"{p}: cannot read the file ({err.strerror or err}); it was not loaded") from err
    except Exception as err:  # unpickling, zip and runtime errors alike: the file is not a checkpoint of ours
        raise error(f"{p}: not a {kind} ({_reason(p, err)}); it was not loaded") from err
    if formats is not None and not (isinstance(data, dict) and data.get("format") in formats):
        raise error(f"{p}: not a {kind} ({_found(data)}); it was not loaded")
    return data
