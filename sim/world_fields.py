"""The checked fields of a world file: one parsed TOML table that knows where it stands in the file, so a
wrong, missing or unknown key fails with a :class:`sim.errors.WorldFileError` naming file, entry and field;
and the values both the reader (:mod:`sim.world_io`) and the writer (:mod:`sim.world_writer`) hold to."""

from __future__ import annotations

import math
from typing import Any, NoReturn

from sim.errors import WorldFileError
from sim.scene import Material, Texture

FORMAT_VERSION = 1
TOP = "(top level)"
"""The entry name of the file's top-level keys in error messages."""
INT64_MAX = 2**63 - 1
"""The largest integer TOML holds (a world's ``seed``)."""

TEXTURE_BY_NAME = {t.name.lower(): t for t in Texture}
MATERIAL_KEYS = ("color", "texture", "scale_m")


class Entry:
    """One table of the file being checked: knows where it is, so errors can say so."""

    def __init__(
        self, source: str, entry: str, data: dict[str, Any], allowed: tuple[str, ...], prefix: str = ""
    ) -> None:
        self.source = source
        self.entry = entry
        self.prefix = prefix
        self.data = data
        for key in data:
            if key not in allowed:
                self.fail(key, f"unknown key (allowed: {', '.join(allowed)})")

    def fail(self, key: str, problem: str) -> NoReturn:
        raise WorldFileError(self.source, self.entry, self.prefix + key, problem)

    def has(self, key: str) -> bool:
        return key in self.data

    def require(self, key: str) -> Any:
        if key not in self.data:
            self.fail(key, "missing (required)")
        return self.data[key]

    def number(self, key: str, default: float | None = None) -> float:
        if key not in self.data:
            if default is None:
                self.fail(key, "missing (required)")
            return default
        return self._as_number(key, self.data[key])

    def _as_number(self, key: str, value: object, what: str = "a number") -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(key, f"wrong type: expected {what}, got {type_name(value)}")
        f = float(value)
        if not math.isfinite(f):
            self.fail(key, f"must be finite, got {f!r}")
        return f

    def vector(self, key: str, n: int, default: tuple[float, ...] | None = None) -> tuple[float, ...]:
        if key not in self.data:
            if default is None:
                self.fail(key, "missing (required)")
            return default
        value = self.data[key]
        if not isinstance(value, list):
            self.fail(key, f"wrong type: expected an array of {n} numbers, got {type_name(value)}")
        if len(value) != n:
            self.fail(key, f"wrong length: expected {n} numbers, got {len(value)}")
        return tuple(self._as_number(key, v, f"an array of {n} numbers") for v in value)

    def string(self, key: str, default: str | None = None) -> str:
        if key not in self.data:
            if default is None:
                self.fail(key, "missing (required)")
            return default
        value = self.data[key]
        if not isinstance(value, str):
            self.fail(key, f"wrong type: expected a string, got {type_name(value)}")
        return value

    def integer(self, key: str, default: int) -> int:
        if key not in self.data:
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"wrong type: expected an integer, got {type_name(value)}")
        return value

    def positive(self, key: str, value: float) -> float:
        if value <= 0.0:
            self.fail(key, f"must be positive, got {value!r}")
        return value

    def non_negative(self, key: str, value: float) -> float:
        if value < 0.0:
            self.fail(key, f"must not be negative, got {value!r}")
        return value

    def interval(self, key: str, default: tuple[float, float] | None = None) -> tuple[float, float]:
        lo, hi = self.vector(key, 2, default)
        if lo > hi:
            self.fail(key, f"must be [min, max] with min <= max, got [{lo!r}, {hi!r}]")
        return (lo, hi)

    def material(self, key: str, default: Material) -> Material:
        if key not in self.data:
            return default
        sub = sub_entry(self.source, self.entry, self.data[key], MATERIAL_KEYS, self.prefix + key)
        return material_from(sub, default)


def type_name(value: object) -> str:
    """How an error names a parsed TOML value's type."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return type(value).__name__  # dates and times


def sub_entry(source: str, entry: str, data: object, allowed: tuple[str, ...], field: str) -> Entry:
    """A table nested in an entry (a material); its keys are reported as ``field.key``."""
    if not isinstance(data, dict):
        raise WorldFileError(source, entry, field, f"wrong type: expected a table, got {type_name(data)}")
    return Entry(source, entry, data, allowed, prefix=field + ".")


def table(source: str, top: dict[str, Any], key: str, allowed: tuple[str, ...]) -> Entry | None:
    """A top-level table ``[key]``, or ``None`` when absent."""
    if key not in top:
        return None
    data = top[key]
    if not isinstance(data, dict):
        raise WorldFileError(source, TOP, key, f"wrong type: expected a table, got {type_name(data)}")
    return Entry(source, key, data, allowed)


def array_of_tables(source: str, top: dict[str, Any], key: str, allowed: tuple[str, ...]) -> list[Entry]:
    """The entries of ``[[key]]``, numbered from 0 in file order (none when absent)."""
    if key not in top:
        return []
    items = top[key]
    if not isinstance(items, list):
        raise WorldFileError(
            source, TOP, key, f"wrong type: expected an array of tables ([[{key}]]), got {type_name(items)}"
        )
    entries = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise WorldFileError(
                source, f"{key}[{i}]", "", f"wrong type: expected a table ([[{key}]]), got {type_name(item)}"
            )
        entries.append(Entry(source, f"{key}[{i}]", item, allowed))
    return entries


def material_from(e: Entry, default: Material) -> Material:
    """A material table (``color``, ``texture``, ``scale_m``; each key optional, ``default``'s otherwise)."""
    color = e.vector("color", 3, default.color)
    for c in color:
        if not 0.0 <= c <= 1.0:
            e.fail("color", f"each component must be in 0..1, got {list(color)!r}")
    texture = default.texture
    if e.has("texture"):
        name = e.string("texture")
        if name not in TEXTURE_BY_NAME:
            e.fail("texture", f"unknown texture name {name!r} (known: {', '.join(TEXTURE_BY_NAME)})")
        texture = TEXTURE_BY_NAME[name]
    scale = e.positive("scale_m", e.number("scale_m", default.scale_m))
    return Material((color[0], color[1], color[2]), texture, scale)
