"""The randomisation of the rendered depth-training data: its ranges, and one draw per pair.

Why: the shipped generator reads brightness as distance and texture patches as far blobs on real
photos. Here every view gets its own materials (a texture family per surface, colours, period,
gloss), lights (number, kind, direction, intensity, colour temperature, ambient), camera (horizontal
field of view 50-100 deg, principal point) and camera effects, so that nothing in the image but
geometry predicts depth. The worlds' geometry and the viewpoints are those of the plain export.

Everything a pair needs is drawn from :func:`pair_rngs` ``(seed, split, world, view)``: three
independent generators (appearance, camera, effects), so a pair does not depend on how many pairs
are exported or where an export resumed, and switching one part off leaves the others' draws as
they were. Pure: arrays and numbers in, arrays and dataclasses out.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from models.depth.camera_effects import NO_EFFECTS, EffectParams
from models.depth.real.camera import Intrinsics
from sim.appearance import (
    DIRECTIONAL,
    ENV_COLS,
    LIGHT_COLS,
    MAT_COLS,
    POINT,
    Family,
    material_row,
    temperature_rgb,
    world_environment,
    world_materials,
)
from sim.surfaces import WALL

FloatArray = npt.NDArray[np.float64]

FAMILY_NAMES = {f.name.lower(): f for f in Family if f is not Family.WORLD}
"""The texture families a surface class may draw (:class:`sim.appearance.Family`, by name)."""


@dataclass(frozen=True)
class LightRanges:
    """Lights of a view (intensities are relative: the exposure normalises the image)."""

    directional: tuple[int, int] = (0, 2)
    """Number of directional lights (sun through a window, a far lamp), inclusive."""
    point: tuple[int, int] = (0, 4)
    """Number of point lights just below the ceiling, inclusive (at least one light in all)."""
    elevation_deg: tuple[float, float] = (5.0, 90.0)
    """Elevation of a directional light above the horizon."""
    intensity: tuple[float, float] = (0.3, 1.5)
    """Log-uniform intensity of a directional light."""
    point_intensity: tuple[float, float] = (0.5, 3.0)
    """Log-uniform intensity of a point light at its own position."""
    point_range_m: tuple[float, float] = (1.5, 6.0)
    """Distance at which a point light falls to half."""
    point_below_ceiling_m: tuple[float, float] = (0.05, 0.6)
    temperature_k: tuple[float, float] = (2700.0, 7500.0)
    """Colour temperature of each light (warm bulbs to overcast daylight)."""
    ambient: tuple[float, float] = (0.02, 0.4)
    """Ambient light (its own colour temperature)."""


@dataclass(frozen=True)
class MaterialRanges:
    """Materials of a view: a family per surface from its class's list (uniformly), then its parameters."""

    floor: tuple[str, ...] = ("wood", "carpet", "tiles", "paint", "concrete", "pattern")
    ceiling: tuple[str, ...] = ("paint", "paint", "tiles", "concrete")
    wall: tuple[str, ...] = ("paint", "paint", "posters", "tiles", "wood", "fabric", "clutter", "brick", "concrete",
                             "pattern")
    obstacle: tuple[str, ...] = ("wood", "fabric", "paint", "clutter", "posters", "tiles", "brick", "concrete",
                                 "carpet", "pattern")
    person: tuple[str, ...] = ("fabric", "paint", "pattern")
    world_p: float = 0.1
    """Probability that a surface keeps its world's own material (the look the plain export has)."""
    period_factor: tuple[float, float] = (0.6, 1.6)
    """Log-uniform factor on each family's typical period, so a pattern's size does not tell the distance."""
    glossy_p: float = 0.3
    """Probability that a surface (not a person) is glossy."""
    gloss: tuple[float, float] = (0.05, 0.5)
    shininess: tuple[float, float] = (8.0, 256.0)
    """Log-uniform highlight exponent of a glossy surface."""
    sky_value: tuple[float, float] = (0.0, 0.8)
    """Brightness of a ray that hits nothing (rare indoors)."""
    fog_p: float = 0.0
    """Probability of fog (a depth cue that rooms do not have; off by default)."""


@dataclass(frozen=True)
class CameraRanges:
    """The rendered camera, mapped into the network's camera like a real one
    (:func:`models.depth.real.mapping.network_pair`)."""

    hfov_deg: tuple[float, float] = (50.0, 100.0)
    """Horizontal field of view, uniform."""
    width: int = 320
    height: int = 240
    """Rendered size (4:3, as the RealSense and Kinect colour streams)."""
    principal_jitter: float = 0.02
    """Principal point offset from the centre, uniform, as a fraction of the image's size."""
    pixel_aspect_jitter: float = 0.0
    """``fy / fx`` within ``1 +- this`` (0: square pixels)."""


@dataclass(frozen=True)
class EffectRanges:
    """Camera effects on the rendered image (:mod:`models.depth.camera_effects`), at the rendered size."""

    exposure: tuple[float, float] = (0.06, 0.4)
    """Mean linear luminance the auto-exposure aims for (low: dark and noisy; high: clipped highlights)."""
    white_balance_sd: float = 0.12
    """Standard deviation of the log gain of red and of blue against green."""
    vignetting: tuple[float, float] = (0.0, 0.5)
    """Light lost in the corners."""
    motion_p: float = 0.3
    motion_px: tuple[float, float] = (1.0, 8.0)
    """Length of a straight motion blur (pixels of the rendered image), any direction."""
    defocus_p: float = 0.3
    defocus_px: tuple[float, float] = (0.5, 2.5)
    """Radius of the defocus disc."""
    shot_noise: tuple[float, float] = (0.0, 0.03)
    """Signal-dependent noise: standard deviation ``shot * sqrt(x)`` on the linear value ``x``."""
    read_noise: tuple[float, float] = (0.0, 0.012)
    """Signal-independent noise (standard deviation, linear)."""
    gamma: tuple[float, float] = (0.8, 1.25)
    """Log-uniform exponent on the sRGB values (the camera's tone curve)."""
    saturation: tuple[float, float] = (0.6, 1.3)
    jpeg_p: float = 0.5
    jpeg_quality: tuple[int, int] = (25, 95)
    h264_p: float = 0.15
    """Share of frames sent through an H.264 encode and decode (ffmpeg, intra frames at a constant QP)."""
    h264_qp: tuple[int, ...] = (24, 30, 34, 38, 42)
    """The QPs an H.264 frame draws from (a few, so frames of one QP go through ffmpeg together)."""


@dataclass(frozen=True)
class RandomizeConfig:
    """What ``uav-oa dataset depth --randomize`` varies, with the ranges of each part.

    ``appearance``: materials and lights (False: the world's own, as the plain export); ``effects``:
    camera effects (False: none); the field of view is always drawn from ``camera`` (a range of one
    value fixes it). Flips follow the split's ``augment``; the plain export's zoom jitter and colour
    augmentation are not used (the zoom would break the metric scale the camera mapping keeps).
    """

    appearance: bool = True
    effects: bool = True
    lights: LightRanges = field(default_factory=LightRanges)
    materials: MaterialRanges = field(default_factory=MaterialRanges)
    camera: CameraRanges = field(default_factory=CameraRanges)
    effect_ranges: EffectRanges = field(default_factory=EffectRanges)
    flip_p: float = 0.5
    """Probability of a horizontal mirror, in splits that augment."""
    salt: int = 0
    """Mixed into every pair's seed: another salt, other draws of the same viewpoints."""

    def __post_init__(self) -> None:
        lo, hi = self.camera.hfov_deg
        if not 10.0 <= lo <= hi <= 170.0:
            raise ValueError(f"RandomizeConfig: hfov_deg must satisfy 10 <= lo <= hi <= 170, got {lo}..{hi}")
        for name in (*self.materials.floor, *self.materials.ceiling, *self.materials.wall, *self.materials.obstacle,
                     *self.materials.person):
            if name not in FAMILY_NAMES:
                raise ValueError(f"RandomizeConfig: unknown texture family {name!r} (families: "
                                 f"{', '.join(FAMILY_NAMES)})")


PROFILES = {
    "wide": RandomizeConfig(),
    "fov": RandomizeConfig(appearance=False, effects=False),
}
"""``--randomize`` profiles: ``wide`` varies everything; ``fov`` only the camera (the worlds' own look),
to tell what the field of view alone does."""


class PairRngs(NamedTuple):
    """The independent generators of one pair."""

    appearance: np.random.Generator
    camera: np.random.Generator
    effects: np.random.Generator


def pair_rngs(seed: int, split: str, world_index: int, view: int, salt: int = 0) -> PairRngs:
    """The generators of view ``view`` of world ``world_index`` in split ``split`` (module docstring)."""
    ss = np.random.SeedSequence([seed, zlib.crc32(split.encode("utf-8")), world_index, view, salt, 0x52414E44])
    a, c, e = (np.random.default_rng(s) for s in ss.spawn(3))
    return PairRngs(a, c, e)


# ---- camera -------------------------------------------------------------------------------------


def draw_intrinsics(rng: np.random.Generator, cfg: CameraRanges) -> Intrinsics:
    """A pinhole camera of ``cfg.width x cfg.height`` pixels with a horizontal FOV in ``cfg.hfov_deg``."""
    hfov = float(rng.uniform(*cfg.hfov_deg))
    fx = (cfg.width / 2.0) / math.tan(math.radians(hfov) / 2.0)
    fy = fx * (1.0 + float(rng.uniform(-cfg.pixel_aspect_jitter, cfg.pixel_aspect_jitter)))
    cx = (cfg.width - 1) / 2.0 + float(rng.uniform(-1.0, 1.0)) * cfg.principal_jitter * cfg.width
    cy = (cfg.height - 1) / 2.0 + float(rng.uniform(-1.0, 1.0)) * cfg.principal_jitter * cfg.height
    return Intrinsics(fx, fy, cx, cy, origin="randomised camera")


def intrinsic_rays(intr: Intrinsics, width: int, height: int) -> FloatArray:
    """(H, W, 3) camera-frame (FLU) rays through the pixel centres of ``intr``, forward component 1
    (as :meth:`flight.camera.CameraModel.ray_directions`, so the ray parameter is planar depth)."""
    u = np.arange(width, dtype=np.float64)
    v = np.arange(height, dtype=np.float64)
    rays = np.empty((height, width, 3), dtype=np.float64)
    rays[..., 0] = 1.0
    rays[..., 1] = -((u - intr.cx) / intr.fx)[None, :]  # left is +y
    rays[..., 2] = -((v - intr.cy) / intr.fy)[:, None]  # up is +z
    return rays


def camera_row(intr: Intrinsics, width: int, height: int) -> list[float]:
    """``hfov_deg, vfov_deg, fx, fy, cx, cy`` (the shards' ``intrinsics`` row)."""
    h, v = intr.fov_deg(width, height)
    return [h, v, intr.fx, intr.fy, intr.cx, intr.cy]


# ---- appearance ---------------------------------------------------------------------------------

# Per family: typical period range (m, log-uniform) and the HSV ranges of its first colour
# (hue, saturation, value; display-referred). The second colour is a darker or lighter version of the
# first, or another draw of the same ranges.
_PERIOD_M: dict[Family, tuple[float, float]] = {
    Family.PAINT: (0.5, 3.0), Family.WOOD: (0.08, 0.3), Family.FABRIC: (0.15, 0.8), Family.CARPET: (0.3, 2.0),
    Family.TILES: (0.1, 1.2), Family.POSTERS: (0.8, 3.0), Family.CLUTTER: (0.25, 1.0), Family.BRICK: (0.2, 0.4),
    Family.CONCRETE: (0.5, 3.0), Family.PATTERN: (0.1, 2.0),
}
_HSV: dict[Family, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    Family.PAINT: ((0.0, 1.0), (0.0, 0.6), (0.35, 0.95)),
    Family.WOOD: ((0.04, 0.12), (0.3, 0.8), (0.25, 0.85)),
    Family.FABRIC: ((0.0, 1.0), (0.1, 0.8), (0.15, 0.85)),
    Family.CARPET: ((0.0, 1.0), (0.0, 0.5), (0.15, 0.7)),
    Family.TILES: ((0.0, 1.0), (0.0, 0.4), (0.4, 0.95)),
    Family.POSTERS: ((0.0, 1.0), (0.0, 0.4), (0.5, 0.95)),
    Family.CLUTTER: ((0.0, 1.0), (0.0, 0.5), (0.05, 0.5)),
    Family.BRICK: ((0.0, 0.08), (0.3, 0.7), (0.3, 0.7)),
    Family.CONCRETE: ((0.0, 1.0), (0.0, 0.1), (0.3, 0.8)),
    Family.PATTERN: ((0.0, 1.0), (0.0, 1.0), (0.1, 0.95)),
}
_SKIN = ((0.02, 0.1), (0.2, 0.6), (0.25, 0.9))


def _hsv_linear(h: float, s: float, v: float) -> FloatArray:
    """HSV (display-referred) -> linear RGB (gamma 2.2), as :mod:`sim.appearance` draws its colours."""
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    rgb = v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return np.asarray(rgb**2.2, dtype=np.float64)


def _colour(rng: np.random.Generator, ranges: tuple[tuple[float, float], ...]) -> FloatArray:
    (h0, h1), (s0, s1), (v0, v1) = ranges
    return _hsv_linear(float(rng.uniform(h0, h1)), float(rng.uniform(s0, s1)), float(rng.uniform(v0, v1)))


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def draw_material(rng: np.random.Generator, names: tuple[str, ...], cfg: MaterialRanges, surface: str) -> FloatArray:
    """One surface's material row: a family from ``names``, colours, period, rotation, shape, gloss."""
    fam = FAMILY_NAMES[names[int(rng.integers(len(names)))]]
    hsv = _SKIN if surface == "head" else _HSV[fam]
    c1 = _colour(rng, hsv)
    c2 = c1 * _log_uniform(rng, 0.25, 2.5) if rng.random() < 0.5 else _colour(rng, hsv)
    if fam in (Family.TILES, Family.BRICK) and rng.random() < 0.7:  # grout and mortar: greys
        c2 = np.full(3, _log_uniform(rng, 0.05, 0.7))
    period = _log_uniform(rng, *_PERIOD_M[fam]) * _log_uniform(rng, *cfg.period_factor)
    if surface in ("floor", "ceiling"):
        angle = float(rng.uniform(0.0, math.pi)) if rng.random() < 0.5 else float(rng.integers(2)) * math.pi / 2
    elif surface in ("wall", "obstacle") and fam in (Family.WOOD, Family.FABRIC, Family.PATTERN):
        angle = float(rng.integers(2)) * math.pi / 2  # panels and cloth run either way
    else:
        angle = 0.0  # posters, shelves, bricks and tiles upright
    glossy = surface not in ("body", "head") and rng.random() < cfg.glossy_p
    gloss = float(rng.uniform(*cfg.gloss)) if glossy else 0.0
    shine = _log_uniform(rng, *cfg.shininess) if glossy else 1.0
    return material_row(fam, np.clip(c1, 0.0, 1.0), np.clip(c2, 0.0, 1.0), period, angle, rng.random(4),
                        int(rng.integers(1, 1 << 20)), gloss, shine)


def draw_materials(
    rng: np.random.Generator, cfg: MaterialRanges, static_labels: npt.ArrayLike, n_dynamic: int, world: FloatArray
) -> FloatArray:
    """The view's material table (planes, static rows, dynamic rows; :func:`sim.appearance.shade`).

    ``static_labels`` (:func:`sim.surfaces.static_surfaces`) tells walls from obstacles; dynamic rows
    come in (body, head) pairs (:class:`sim.humans.Crowd`); ``world`` is the world's own table
    (:func:`sim.appearance.world_materials`), which a surface keeps with probability ``cfg.world_p``.
    """
    labels = np.asarray(static_labels)
    classes = ["floor", "ceiling", *("wall" if lab == WALL else "obstacle" for lab in labels),
               *("body" if k % 2 == 0 else "head" for k in range(n_dynamic))]
    lists = {"floor": cfg.floor, "ceiling": cfg.ceiling, "wall": cfg.wall, "obstacle": cfg.obstacle,
             "body": cfg.person, "head": ("paint",)}
    if len(world) != len(classes):
        raise ValueError(f"the world's table has {len(world)} rows for {len(classes)} surfaces")
    rows = np.empty((len(classes), MAT_COLS), dtype=np.float64)
    for i, cls in enumerate(classes):
        keep = rng.random() < cfg.world_p
        rows[i] = draw_material(rng, lists[cls], cfg, cls)  # drawn either way: the stream does not depend on keep
        if keep:
            rows[i] = world[i]
    return rows


def draw_lights(
    rng: np.random.Generator, cfg: LightRanges, bounds: tuple[float, float, float, float], ceiling_z: float
) -> tuple[FloatArray, FloatArray]:
    """The view's lights (L, LIGHT_COLS) and ambient (RGB), in a world of ``bounds`` under ``ceiling_z``."""
    n_dir = int(rng.integers(cfg.directional[0], cfg.directional[1] + 1))
    n_point = int(rng.integers(cfg.point[0], cfg.point[1] + 1))
    if n_dir + n_point == 0:
        n_dir, n_point = (1, 0) if rng.random() < 0.5 else (0, 1)
    rows = np.zeros((n_dir + n_point, LIGHT_COLS), dtype=np.float64)
    x0, x1, y0, y1 = bounds
    for k in range(n_dir + n_point):
        colour = temperature_rgb(float(rng.uniform(*cfg.temperature_k)))
        if k < n_dir:
            az = float(rng.uniform(0.0, 2.0 * math.pi))
            el = math.radians(float(rng.uniform(*cfg.elevation_deg)))
            rows[k, 0] = DIRECTIONAL
            rows[k, 1:4] = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
            rows[k, 4:7] = colour * _log_uniform(rng, *cfg.intensity)
        else:
            rows[k, 0] = POINT
            rows[k, 1:4] = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)),
                            ceiling_z - float(rng.uniform(*cfg.point_below_ceiling_m)))
            rows[k, 4:7] = colour * _log_uniform(rng, *cfg.point_intensity)
            rows[k, 7] = float(rng.uniform(*cfg.point_range_m))
    ambient = temperature_rgb(float(rng.uniform(*cfg.temperature_k))) * float(rng.uniform(*cfg.ambient))
    return rows, ambient


class Appearance(NamedTuple):
    """One view's shading inputs (:func:`sim.appearance.shade`)."""

    materials: FloatArray
    lights: FloatArray
    env: FloatArray


def draw_appearance(
    rng: np.random.Generator, cfg: RandomizeConfig, static_labels: npt.ArrayLike, planes: np.ndarray,
    static_prims: np.ndarray, dynamic_prims: np.ndarray, world_light: np.ndarray,
    bounds: tuple[float, float, float, float], ceiling_z: float,
) -> Appearance:
    """Materials, lights and environment of one view; the world's own with ``cfg.appearance`` off."""
    world = world_materials(planes, static_prims, dynamic_prims)
    if not cfg.appearance:
        lights, env = world_environment(world_light)
        return Appearance(world, lights, env)
    mats = draw_materials(rng, cfg.materials, static_labels, len(dynamic_prims), world)
    lights, ambient = draw_lights(rng, cfg.lights, bounds, ceiling_z)
    m = cfg.materials
    sky = _hsv_linear(float(rng.random()), float(rng.uniform(0.0, 0.5)), float(rng.uniform(*m.sky_value)))
    fog = rng.random() < m.fog_p
    env = np.zeros(ENV_COLS, dtype=np.float64)
    env[0:3], env[3:6] = ambient, sky
    env[6:8] = (float(rng.uniform(4.0, 10.0)), float(rng.uniform(8.0, 30.0))) if fog else (0.0, 0.0)
    return Appearance(mats, lights, env)


# ---- camera effects -----------------------------------------------------------------------------


def draw_effects(rng: np.random.Generator, cfg: EffectRanges) -> EffectParams:
    """One draw of the camera effects (:class:`models.depth.camera_effects.EffectParams`)."""
    wb = np.exp(rng.normal(0.0, cfg.white_balance_sd, 2))
    motion = rng.random() < cfg.motion_p
    defocus = rng.random() < cfg.defocus_p
    jpeg = rng.random() < cfg.jpeg_p
    h264 = rng.random() < cfg.h264_p
    return EffectParams(
        exposure=float(rng.uniform(*cfg.exposure)),
        white_balance=(float(wb[0]), 1.0, float(wb[1])),
        vignetting=float(rng.uniform(*cfg.vignetting)),
        motion_px=float(rng.uniform(*cfg.motion_px)) if motion else 0.0,
        motion_angle_deg=float(rng.uniform(0.0, 180.0)),
        defocus_px=float(rng.uniform(*cfg.defocus_px)) if defocus else 0.0,
        shot_noise=float(rng.uniform(*cfg.shot_noise)),
        read_noise=float(rng.uniform(*cfg.read_noise)),
        gamma=_log_uniform(rng, *cfg.gamma),
        saturation=float(rng.uniform(*cfg.saturation)),
        jpeg_quality=int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1)) if jpeg else 0,
        h264_qp=int(cfg.h264_qp[int(rng.integers(len(cfg.h264_qp)))]) if h264 else 0,
        noise_seed=int(rng.integers(0, 1 << 31)),
    )


def pair_draws(
    rngs: PairRngs, cfg: RandomizeConfig, static_labels: npt.ArrayLike, planes: np.ndarray,
    static_prims: np.ndarray, dynamic_prims: np.ndarray, world_light: np.ndarray,
    bounds: tuple[float, float, float, float], ceiling_z: float, flip_allowed: bool,
) -> tuple[Intrinsics, Appearance, EffectParams, bool]:
    """Everything one pair draws: its camera, appearance, effects and flip."""
    intr = draw_intrinsics(rngs.camera, cfg.camera)
    flip = bool(rngs.camera.random() < cfg.flip_p) and flip_allowed
    app = draw_appearance(rngs.appearance, cfg, static_labels, planes, static_prims, dynamic_prims, world_light,
                          bounds, ceiling_z)
    fx = draw_effects(rngs.effects, cfg.effect_ranges)
    return intr, app, (fx if cfg.effects else NO_EFFECTS), flip
