"""Writing world files: :func:`dump_world` emits the TOML of :mod:`sim.world_io`'s schema (the standard
library has no TOML writer), every key in canonical order and every float with :func:`repr`, so
``load_world(dump_world(w)) == w`` holds exactly."""

from __future__ import annotations

import math
import os
from pathlib import Path

from sim.scene import Material, Texture, World
from sim.world_fields import FORMAT_VERSION, INT64_MAX

_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _str(s: str) -> str:
    """A TOML basic string."""
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _num(v: float) -> str:
    """A TOML float: Python's shortest round-trip repr (``1.0``, ``1e-05``, ``-0.0``)."""
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"world files hold finite numbers only, got {f!r}")
    return repr(f)


def _int(v: int) -> str:
    if not 0 <= int(v) <= INT64_MAX:
        raise ValueError(f"integer out of range for a world file: {v}")
    return str(int(v))


def _vec(v: tuple[float, ...]) -> str:
    return "[" + ", ".join(_num(x) for x in v) + "]"


def _material_inline(m: Material) -> str:
    return (
        f"{{ color = {_vec(m.color)}, texture = {_str(Texture(m.texture).name.lower())}, "
        f"scale_m = {_num(m.scale_m)} }}"
    )


def _material_table(header: str, m: Material) -> list[str]:
    return [
        f"[{header}]",
        f"color = {_vec(m.color)}",
        f"texture = {_str(Texture(m.texture).name.lower())}",
        f"scale_m = {_num(m.scale_m)}",
        "",
    ]


def dump_world(world: World) -> str:
    """The world as TOML text in the schema above (every key written; canonical order)."""
    w = world
    lines = [
        "# uav-oa world file; schema: sim.world_io (module docstring)",
        f"format_version = {FORMAT_VERSION}",
        f"name = {_str(w.name)}",
        f"generator = {_str(w.generator)}",
        f"seed = {_int(w.seed)}",
        f"description = {_str(w.description)}",
        f"floor_z = {_num(w.floor_z)}",
        f"ceiling_z = {_num(w.ceiling_z)}",
        "",
    ]
    lines += _material_table("floor", w.floor)
    lines += _material_table("ceiling", w.ceiling)
    lines += [
        "[lighting]",
        f"direction = {_vec(w.lighting.direction)}",
        f"ambient = {_num(w.lighting.ambient)}",
        f"color = {_vec(w.lighting.color)}",
        "",
        "[spawn]",
        f"x = {_vec(w.spawn.x)}",
        f"y = {_vec(w.spawn.y)}",
        f"yaw = {_vec(w.spawn.yaw)}",
        "",
    ]
    if w.goal is not None:
        lines += [
            "[goal]",
            f"x = {_num(w.goal.x)}",
            f"y = {_num(w.goal.y)}",
            f"radius_m = {_num(w.goal.radius_m)}",
            "",
        ]
    for b in w.boxes:
        lines += [
            "[[boxes]]",
            f"kind = {_str(b.kind)}",
            f"center = {_vec(b.center)}",
            f"size = {_vec(b.size)}",
            f"yaw_deg = {_num(b.yaw_deg)}",
            f"material = {_material_inline(b.material)}",
            "",
        ]
    for c in w.cylinders:
        lines += [
            "[[cylinders]]",
            f"kind = {_str(c.kind)}",
            f"center = {_vec(c.center)}",
            f"radius = {_num(c.radius)}",
            f"z_min = {_num(c.z_min)}",
            f"z_max = {_num(c.z_max)}",
            f"material = {_material_inline(c.material)}",
            "",
        ]
    for s in w.spheres:
        lines += [
            "[[spheres]]",
            f"kind = {_str(s.kind)}",
            f"center = {_vec(s.center)}",
            f"radius = {_num(s.radius)}",
            f"material = {_material_inline(s.material)}",
            "",
        ]
    for h in w.humans:
        lines += [
            "[[humans]]",
            f"start = {_vec(h.start)}",
            f"speed_m_s = {_num(h.speed_m_s)}",
            f"height_m = {_num(h.height_m)}",
            f"body_radius_m = {_num(h.body_radius_m)}",
            f"head_radius_m = {_num(h.head_radius_m)}",
            f"material = {_material_inline(h.material)}",
            f"skin = {_material_inline(h.skin)}",
            "",
        ]
    return "\n".join(lines).rstrip("\n") + "\n"


def save_world(world: World, path: str | os.PathLike[str]) -> None:
    """Write ``world`` to ``path`` (UTF-8, ``\\n`` line ends), replacing the file atomically."""
    target = Path(path)
    text = dump_world(world)
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(text, encoding="utf-8", newline="\n")
    os.replace(tmp, target)
