"""Appearance drawn per view: the ray caster's hits shaded from a material table and a set of lights.

Why a second pass: a depth network trained on images must read depth from geometry, not from how a
world happens to be painted and lit. :func:`sim.raycast.render_depth_hits` gives, per pixel, what its
ray hit (source, row, face, planar depth, normal); :func:`shade` colours those hits from arrays that can
be redrawn for every view -- one :data:`MAT_COLS` row per surface, one :data:`LIGHT_COLS` row per light
and the :data:`ENV_COLS` environment -- so appearance varies freely while the depth is neither an input
nor an output here (it cannot change).

Shading, in linear RGB, without shadows: the albedo of the surface's texture family times
``ambient + sum_lights max(0, n.l) * attenuation * light``, plus a Blinn-Phong highlight
``gloss * max(0, n.h) ** shininess`` per light (glossy paint, tiles, plastic), then an optional fog
towards the sky colour beyond ``fog_start`` (``fog_length <= 0``: none). A directional light has
attenuation 1; a point light ``1 / (1 + (r / range) ** 2)`` at distance ``r``.

Texture families (:class:`Family`), each from two colours, a period (m), a rotation, four shape
parameters in [0, 1) and a seed that moves the pattern's lattice (two surfaces of one family differ):
paint (blotchy, speckled), wood (staggered planks with grain), fabric (a weave, some plaid), carpet
(fine fibres, blotches, some diamond motifs), tiles (grout, per-tile tone, some running bond or
checker), posters (framed prints of bands, text or photo-like blobs on a painted wall), clutter
(shelves of small objects), brick, concrete (some terrazzo), pattern (the world textures' brightness
patterns recoloured in two colours, the Shift-* set excluded) and ``WORLD``: the world's own material
(``p0`` its texture id), which :func:`world_materials` and :func:`world_environment` use to reproduce
:func:`sim.raycast.render_rgbd`'s image.
"""

from __future__ import annotations

import enum
import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.raycast import FOG_LENGTH_M, FOG_START_M, SKY_RGB, SRC_NONE, SRC_PLANE, SRC_STATIC, surface_point
from sim.scene import C_COLOR, C_TEX_SCALE, C_TEXTURE, Texture
from sim.textures import fbm2, hash2, texture_factor, value_noise

FloatArray = npt.NDArray[np.float64]


class Family(enum.IntEnum):
    """Texture families of a material row (column ``M_FAMILY``)."""

    WORLD = 0
    PAINT = 1
    WOOD = 2
    FABRIC = 3
    CARPET = 4
    TILES = 5
    POSTERS = 6
    CLUTTER = 7
    BRICK = 8
    CONCRETE = 9
    PATTERN = 10


# Material row layout.
M_FAMILY = 0
M_COLOR1 = 1  # 1..3 linear RGB
M_COLOR2 = 4  # 4..6
M_SCALE = 7  # period (m)
M_ANGLE = 8  # rotation of the pattern in its surface (rad)
M_P = 9  # 9..12 shape parameters in [0, 1) (WORLD: p0 = the world's texture id)
M_SEED = 13  # lattice offset (an integer)
M_GLOSS = 14  # highlight weight (0: matte)
M_SHINE = 15  # highlight exponent
MAT_COLS = 16

# Light row layout.
L_KIND = 0  # 0 directional, 1 point
L_VEC = 1  # 1..3 unit direction towards the light, or the point light's position
L_RGB = 4  # 4..6 linear colour times intensity
L_RANGE = 7  # point light: distance (m) at which it falls to half
LIGHT_COLS = 8
DIRECTIONAL, POINT = 0, 1

# Environment layout.
E_AMBIENT = 0  # 0..2 linear RGB
E_SKY = 3  # 3..5 colour of a ray that hits nothing
E_FOG_START = 6
E_FOG_LENGTH = 7  # <= 0: no fog
ENV_COLS = 8

PATTERN_TEXTURES = (Texture.CHECKER, Texture.STRIPES, Texture.BRICK, Texture.NOISE, Texture.WOOD, Texture.TILES)
"""The world textures the ``PATTERN`` family recolours (not the Shift-* set, kept unseen for the shift test)."""

_TWO_PI = 2.0 * math.pi
_F_WORLD = int(Family.WORLD)
_F_PAINT = int(Family.PAINT)
_F_WOOD = int(Family.WOOD)
_F_FABRIC = int(Family.FABRIC)
_F_CARPET = int(Family.CARPET)
_F_TILES = int(Family.TILES)
_F_POSTERS = int(Family.POSTERS)
_F_CLUTTER = int(Family.CLUTTER)
_F_BRICK = int(Family.BRICK)
_F_CONCRETE = int(Family.CONCRETE)
_PATTERN_IDS = np.array([int(t) for t in PATTERN_TEXTURES], dtype=np.int64)
_N_PATTERNS = len(PATTERN_TEXTURES)


# ---- colour helpers (scalars, for the compiled code) ---------------------------------------------


@njit(cache=True, fastmath=False)
def _frac(x: float) -> float:
    return x - math.floor(x)


@njit(cache=True, fastmath=False)
def _hash3(i: int, j: int, s: int) -> float:
    """A repeatable value in [0, 1) for lattice point (i, j) of seed s."""
    return hash2(i * 7 + s * 1013, j * 13 - s * 7919)


@njit(cache=True, fastmath=False)
def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    """HSV (all 0..1, display-referred) -> linear RGB (gamma 2.2)."""
    h6 = _frac(h) * 6.0
    k = math.floor(h6)
    f = h6 - k
    p = v * (1.0 - s)
    q = v * (1.0 - s * f)
    t = v * (1.0 - s * (1.0 - f))
    if k == 0:
        r, g, b = v, t, p
    elif k == 1:
        r, g, b = q, v, p
    elif k == 2:
        r, g, b = p, v, t
    elif k == 3:
        r, g, b = p, q, v
    elif k == 4:
        r, g, b = t, p, v
    else:
        r, g, b = v, p, q
    return r**2.2, g**2.2, b**2.2


@njit(cache=True, fastmath=False)
def _mix(r1: float, g1: float, b1: float, r2: float, g2: float, b2: float, m: float) -> tuple[float, float, float]:
    return r1 + (r2 - r1) * m, g1 + (g2 - g1) * m, b1 + (b2 - b1) * m


@njit(cache=True, fastmath=False)
def _hashed_colour(i: int, j: int, s: int) -> tuple[float, float, float]:
    """A random, often saturated colour for lattice point (i, j): posters and clutter."""
    return _hsv(_hash3(i, j, s + 1), 0.2 + 0.8 * _hash3(i, j, s + 2), 0.25 + 0.75 * _hash3(i, j, s + 3))


# ---- texture families ----------------------------------------------------------------------------


@njit(cache=True, fastmath=False)
def _wood(u: float, v: float, p0: float, p1: float, p2: float, s: int) -> tuple[float, float, float]:
    """(mix towards colour 2, brightness, unused): planks one period wide along u, staggered, with grain."""
    length = 2.0 + 6.0 * p0
    row = math.floor(v)
    uu = u + _hash3(int(row), 0, s) * length
    col = math.floor(uu / length)
    fv = v - row
    fu = uu - col * length
    h = _hash3(int(col), int(row), s)
    rings = 3.0 + 9.0 * p2
    grain = 0.5 + 0.5 * math.sin(_TWO_PI * (fv * rings + 1.5 * value_noise(0.4 * uu + 17.0 * h, 3.0 * fv)))
    m = min(1.0, 0.8 * p1 * h + 0.5 * grain * grain)
    seam = 0.55 if (fv < 0.025 or fu < 0.012) else 1.0
    return m, seam * (0.9 + 0.2 * h), 0.0


@njit(cache=True, fastmath=False)
def _fabric(u: float, v: float, p0: float, p1: float, p2: float) -> tuple[float, float, float]:
    threads = 6.0 + 18.0 * p0
    a = 0.5 + 0.5 * math.sin(_TWO_PI * u * threads)
    b = 0.5 + 0.5 * math.sin(_TWO_PI * v * threads)
    weave = a * b + (1.0 - a) * (1.0 - b)
    f = 0.82 + 0.22 * weave + 0.12 * (value_noise(3.0 * u, 3.0 * v) - 0.5)
    m = 0.0
    if p1 > 0.5:  # plaid
        w = 0.15 + 0.25 * p2
        m = 0.5 * ((1.0 if _frac(u) < w else 0.0) + (1.0 if _frac(v) < w else 0.0))
    return m, f, 0.0


@njit(cache=True, fastmath=False)
def _carpet(u: float, v: float, p0: float, p1: float, p2: float) -> tuple[float, float, float]:
    fine = value_noise(30.0 * u, 30.0 * v)
    blot = fbm2(1.5 * u, 1.5 * v)
    m = min(1.0, max(0.0, (0.3 + 0.7 * p0) * (blot - 0.3) * 1.6))
    if p1 > 0.6:  # a diamond motif
        du = abs(_frac(u) - 0.5)
        dv = abs(_frac(v) - 0.5)
        if du + dv < 0.2 + 0.2 * p2:
            m = 1.0 - 0.5 * m
    return m, 0.75 + 0.4 * fine, 0.0


@njit(cache=True, fastmath=False)
def _tiles(u: float, v: float, p0: float, p1: float, p2: float, p3: float, s: int) -> tuple[float, float, float]:
    """(mix: 1 = grout, brightness, 1 when the tile takes the checker's second tone)."""
    aspect = 1.0 + p0
    vv = v * aspect
    row = math.floor(vv)
    uu = u + (0.5 * (int(row) & 1) if 0.5 < p3 <= 0.75 else 0.0)  # running bond
    col = math.floor(uu)
    grout = 0.015 + 0.06 * p1
    if uu - col < grout or (vv - row) < grout * aspect:
        return 1.0, 1.0, 0.0
    tone = 1.0 + 0.3 * p2 * (_hash3(int(col), int(row), s) - 0.5)
    checker = 1.0 if (p3 > 0.75 and ((int(col) + int(row)) & 1) == 1) else 0.0
    return 0.0, tone, checker


@njit(cache=True, fastmath=False)
def _brick(u: float, v: float, p1: float, p2: float, s: int) -> tuple[float, float, float]:
    vv = 2.0 * v
    row = math.floor(vv)
    uu = u + 0.5 * (int(row) & 1)
    col = math.floor(uu)
    mortar = 0.03 + 0.05 * p1
    if uu - col < mortar or vv - row < 2.0 * mortar:
        return 1.0, 1.0, 0.0
    h = _hash3(int(col), int(row), s)
    return 0.35 * p2 * h, 0.75 + 0.45 * h, 0.0


@njit(cache=True, fastmath=False)
def _concrete(u: float, v: float, p0: float) -> tuple[float, float, float]:
    f = 0.8 + 0.35 * fbm2(4.0 * u, 4.0 * v)
    m = 0.0
    if p0 > 0.5 and value_noise(60.0 * u, 60.0 * v) > 0.78:  # terrazzo chips
        m = 1.0
    return m, f, 0.0


@njit(cache=True, fastmath=False)
def _poster(u: float, v: float, p0: float, s: int) -> tuple[bool, float, float, float]:
    """A print in this period-sized cell of the wall: (inside, r, g, b)."""
    i = math.floor(u)
    j = math.floor(v)
    if _hash3(i, j, s) > 0.35 + 0.5 * p0:
        return False, 0.0, 0.0, 0.0
    w = 0.3 + 0.5 * _hash3(i, j, s + 4)
    h = 0.3 + 0.55 * _hash3(i, j, s + 5)
    x0 = (1.0 - w) * _hash3(i, j, s + 6)
    y0 = (1.0 - h) * _hash3(i, j, s + 7)
    x = (u - i - x0) / w
    y = (v - j - y0) / h
    if x < 0.0 or x > 1.0 or y < 0.0 or y > 1.0:
        return False, 0.0, 0.0, 0.0
    if x < 0.03 or x > 0.97 or y < 0.03 or y > 0.97:  # the frame
        fr, fg, fb = _hsv(0.0, 0.0, 0.1 + 0.85 * _hash3(i, j, s + 8))
        return True, fr, fg, fb
    kind = _hash3(i, j, s + 9)
    if kind < 0.35:  # bands of colour
        band = math.floor(y * (2.0 + 4.0 * _hash3(i, j, s + 10)))
        r, g, b = _hashed_colour(i * 31 + band, j, s)
        return True, r, g, b
    if kind < 0.6:  # text: dark lines on a light sheet
        line = math.floor(y * 14.0)
        ink = (y * 14.0 - line) < 0.45 and x < 0.35 + 0.6 * _hash3(i * 17 + int(line), j, s)
        shade_ = 0.08 if ink else 0.85
        return True, shade_, shade_, shade_ * 0.95
    r1, g1, b1 = _hashed_colour(i, j * 5 + 1, s)  # photo-like: two colours in soft blobs
    r2, g2, b2 = _hashed_colour(i, j * 5 + 2, s)
    m = fbm2(3.0 * x + 11.0 * _hash3(i, j, s + 11), 3.0 * y)
    r, g, b = _mix(r1, g1, b1, r2, g2, b2, m)
    return True, r, g, b


@njit(cache=True, fastmath=False)
def _clutter(u: float, v: float, p0: float, s: int) -> tuple[bool, float, float, float]:
    """Shelves of small objects: (on an object, r, g, b); off an object the back or a shelf board."""
    for octave in range(2):
        k = 1.0 if octave == 0 else 2.3
        uu = u * k + 0.37 * octave
        vv = v * k
        i = math.floor(uu)
        j = math.floor(vv)
        if _hash3(i, j, s + 20 + octave) > 0.55 + 0.4 * p0:
            continue
        x = uu - i
        y = vv - j
        x0 = 0.05 + 0.35 * _hash3(i, j, s + 22)
        x1 = 0.6 + 0.35 * _hash3(i, j, s + 23)
        y1 = 0.5 + 0.45 * _hash3(i, j, s + 24)
        if x0 <= x <= x1 and 0.08 <= y <= y1:
            r, g, b = _hashed_colour(i, j * 3 + octave, s)
            f = 0.7 + 0.3 * (y - 0.08) / max(1e-6, y1 - 0.08) + 0.15 * (value_noise(9.0 * x, 9.0 * y) - 0.5)
            return True, r * f, g * f, b * f
    return False, 0.0, 0.0, 0.0


@njit(cache=True, fastmath=False)
def albedo(
    fam: int, r1: float, g1: float, b1: float, r2: float, g2: float, b2: float,
    p0: float, p1: float, p2: float, p3: float, s: int, u: float, v: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Linear albedo of family ``fam`` at pattern coordinates (u, v) (one unit = one period)."""
    if fam == _F_WORLD:
        f = texture_factor(int(p0), u, v)
        return r1 * f, g1 * f, b1 * f
    if fam == _F_PAINT:
        f = 1.0 + 0.3 * p0 * (value_noise(u + 0.1 * s, v) - 0.5) + 0.1 * p1 * (value_noise(50.0 * u, 50.0 * v) - 0.5)
        return r1 * f, g1 * f, b1 * f
    if fam == _F_POSTERS:
        inside, r, g, b = _poster(u, v, p0, s)
        if inside:
            return r, g, b
        f = 1.0 + 0.15 * p1 * (value_noise(u, v) - 0.5)
        return r1 * f, g1 * f, b1 * f
    if fam == _F_CLUTTER:
        on, r, g, b = _clutter(u, v, p0, s)
        if on:
            return r, g, b
        if _frac(v) < 0.08:  # a shelf board
            return r2, g2, b2
        return r1, g1, b1
    if fam == _F_WOOD:
        m, f, _ = _wood(u, v, p0, p1, p2, s)
    elif fam == _F_FABRIC:
        m, f, _ = _fabric(u, v, p0, p1, p2)
    elif fam == _F_CARPET:
        m, f, _ = _carpet(u, v, p0, p1, p2)
    elif fam == _F_TILES:
        m, f, checker = _tiles(u, v, p0, p1, p2, p3, s)
        if checker > 0.0:  # the checker's second tone: halfway to colour 2
            r, g, b = _mix(r1, g1, b1, r2, g2, b2, 0.6)
            return r * f, g * f, b * f
    elif fam == _F_BRICK:
        m, f, _ = _brick(u, v, p1, p2, s)
    elif fam == _F_CONCRETE:
        m, f, _ = _concrete(u, v, p0)
    else:  # PATTERN: a world texture's brightness pattern, as a blend of the two colours
        tex = _PATTERN_IDS[min(int(p0 * _N_PATTERNS), _N_PATTERNS - 1)]
        m = min(1.0, max(0.0, (1.1 - texture_factor(tex, u, v)) / 0.5))
        f = 1.0
    r, g, b = _mix(r1, g1, b1, r2, g2, b2, m)
    return r * f, g * f, b * f


# ---- the shading kernel --------------------------------------------------------------------------


@njit(cache=True, fastmath=False, error_model="numpy")
def _shade_kernel(
    ids: npt.NDArray[np.int64],
    geo: FloatArray,
    rays: FloatArray,
    origin: FloatArray,
    rot: FloatArray,
    prims: FloatArray,
    dyn: FloatArray,
    materials: FloatArray,
    n_planes: int,
    lights: FloatArray,
    env: FloatArray,
    out: npt.NDArray[np.float32],
) -> None:
    H = rays.shape[0]
    W = rays.shape[1]
    n_static = prims.shape[0]
    n_lights = lights.shape[0]
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    fog_start = env[E_FOG_START]
    fog_len = env[E_FOG_LENGTH]
    for row in range(H):
        for col in range(W):
            src = ids[row, col, 0]
            if src == SRC_NONE:
                out[row, col, 0] = env[E_SKY]
                out[row, col, 1] = env[E_SKY + 1]
                out[row, col, 2] = env[E_SKY + 2]
                continue
            idx = ids[row, col, 1]
            face = ids[row, col, 2]
            t = geo[row, col, 0]
            cx = rays[row, col, 0]
            cy = rays[row, col, 1]
            cz = rays[row, col, 2]
            dx = rot[0, 0] * cx + rot[0, 1] * cy + rot[0, 2] * cz
            dy = rot[1, 0] * cx + rot[1, 1] * cy + rot[1, 2] * cz
            dz = rot[2, 0] * cx + rot[2, 1] * cy + rot[2, 2] * cz
            wx = ox + t * dx
            wy = oy + t * dy
            wz = oz + t * dz
            if src == SRC_PLANE:
                nx_, ny_, nz_, u, v = 0.0, 0.0, geo[row, col, 3], wx, wy
                m = idx
            elif src == SRC_STATIC:
                nx_, ny_, nz_, u, v = surface_point(
                    prims[idx, 0], prims[idx, 1], prims[idx, 2], prims[idx, 3], prims[idx, 4], prims[idx, 5],
                    prims[idx, 6], prims[idx, 7], prims[idx, 8], face, wx, wy, wz,
                )  # fmt: skip
                m = n_planes + idx
            else:
                nx_, ny_, nz_, u, v = surface_point(
                    dyn[idx, 0], dyn[idx, 1], dyn[idx, 2], dyn[idx, 3], dyn[idx, 4], dyn[idx, 5],
                    dyn[idx, 6], dyn[idx, 7], dyn[idx, 8], face, wx, wy, wz,
                )  # fmt: skip
                m = n_planes + n_static + idx
            ca = math.cos(materials[m, M_ANGLE])
            sa = math.sin(materials[m, M_ANGLE])
            scale = materials[m, M_SCALE]
            seed = int(materials[m, M_SEED])
            pu = (ca * u + sa * v) / scale + 0.7548776662 * seed
            pv = (ca * v - sa * u) / scale + 0.5698402910 * seed
            ar, ag, ab = albedo(
                int(materials[m, M_FAMILY]), materials[m, M_COLOR1], materials[m, M_COLOR1 + 1],
                materials[m, M_COLOR1 + 2], materials[m, M_COLOR2], materials[m, M_COLOR2 + 1],
                materials[m, M_COLOR2 + 2], materials[m, M_P], materials[m, M_P + 1], materials[m, M_P + 2],
                materials[m, M_P + 3], seed, pu, pv,
            )  # fmt: skip
            if nx_ * dx + ny_ * dy + nz_ * dz > 0.0:  # seen from behind
                nx_ = -nx_
                ny_ = -ny_
                nz_ = -nz_
            dn = math.sqrt(dx * dx + dy * dy + dz * dz)
            vx = -dx / dn
            vy = -dy / dn
            vz = -dz / dn
            gloss = materials[m, M_GLOSS]
            shine = materials[m, M_SHINE]
            lr = env[E_AMBIENT]
            lg = env[E_AMBIENT + 1]
            lb = env[E_AMBIENT + 2]
            sr = 0.0
            sg = 0.0
            sb = 0.0
            for k in range(n_lights):
                if lights[k, L_KIND] == DIRECTIONAL:
                    lx = lights[k, L_VEC]
                    ly = lights[k, L_VEC + 1]
                    lz = lights[k, L_VEC + 2]
                    att = 1.0
                else:
                    lx = lights[k, L_VEC] - wx
                    ly = lights[k, L_VEC + 1] - wy
                    lz = lights[k, L_VEC + 2] - wz
                    d2 = lx * lx + ly * ly + lz * lz
                    dl = math.sqrt(d2) if d2 > 0.0 else 1.0
                    lx /= dl
                    ly /= dl
                    lz /= dl
                    rng_ = lights[k, L_RANGE]
                    att = 1.0 / (1.0 + d2 / (rng_ * rng_))
                lam = nx_ * lx + ny_ * ly + nz_ * lz
                if lam <= 0.0:
                    continue
                w = lam * att
                lr += w * lights[k, L_RGB]
                lg += w * lights[k, L_RGB + 1]
                lb += w * lights[k, L_RGB + 2]
                if gloss > 0.0:
                    hx = lx + vx
                    hy = ly + vy
                    hz = lz + vz
                    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
                    nh = (nx_ * hx + ny_ * hy + nz_ * hz) / hn if hn > 0.0 else 0.0
                    if nh > 0.0:
                        spec = gloss * att * nh**shine
                        sr += spec * lights[k, L_RGB]
                        sg += spec * lights[k, L_RGB + 1]
                        sb += spec * lights[k, L_RGB + 2]
            r = ar * lr + sr
            g = ag * lg + sg
            b = ab * lb + sb
            if fog_len > 0.0 and t > fog_start:
                fw = math.exp(-(t - fog_start) / fog_len)
                r = r * fw + env[E_SKY] * (1.0 - fw)
                g = g * fw + env[E_SKY + 1] * (1.0 - fw)
                b = b * fw + env[E_SKY + 2] * (1.0 - fw)
            out[row, col, 0] = r
            out[row, col, 1] = g
            out[row, col, 2] = b


def shade(
    hits: tuple[npt.NDArray[np.int64], FloatArray],
    rays: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    static_prims: np.ndarray,
    dynamic_prims: np.ndarray,
    materials: np.ndarray,
    lights: np.ndarray,
    env: np.ndarray,
    n_planes: int = 2,
) -> npt.NDArray[np.float32]:
    """(H, W, 3) float32 linear RGB of the hits of one frame (:func:`sim.raycast.render_depth_hits`).

    ``materials`` has a row per plane (``n_planes``: floor, ceiling), then per static row, then per
    dynamic row, in the ray caster's order; ``lights`` (L, :data:`LIGHT_COLS`); ``env``
    (:data:`ENV_COLS`,). Values are not clipped (an exposure comes later).
    """
    ids, geo = hits
    prims = np.ascontiguousarray(static_prims, dtype=np.float64)
    dyn = np.ascontiguousarray(dynamic_prims, dtype=np.float64)
    mats = np.ascontiguousarray(materials, dtype=np.float64)
    need = n_planes + prims.shape[0] + dyn.shape[0]
    if mats.ndim != 2 or mats.shape[1] != MAT_COLS or mats.shape[0] != need:
        raise ValueError(f"materials must be ({need}, {MAT_COLS}) for {n_planes} planes, {prims.shape[0]} static "
                         f"and {dyn.shape[0]} dynamic rows, got {mats.shape}")
    if np.any(mats[:, M_SCALE] <= 0.0):
        raise ValueError("every material needs a period (scale) > 0")
    lt = np.ascontiguousarray(lights, dtype=np.float64).reshape(-1, LIGHT_COLS)
    ev = np.ascontiguousarray(env, dtype=np.float64).reshape(ENV_COLS)
    r = np.ascontiguousarray(rays, dtype=np.float64)
    out = np.empty((r.shape[0], r.shape[1], 3), dtype=np.float32)
    _shade_kernel(ids, geo, r, np.ascontiguousarray(origin, np.float64).reshape(3),
                  np.ascontiguousarray(rotation, np.float64), prims, dyn, mats, int(n_planes), lt, ev, out)
    return out


# ---- the world's own look -------------------------------------------------------------------------


def material_row(
    family: Family, color1: tuple[float, float, float] | npt.ArrayLike, color2: npt.ArrayLike = (0.0, 0.0, 0.0),
    scale_m: float = 1.0, angle_rad: float = 0.0, params: npt.ArrayLike = (0.0, 0.0, 0.0, 0.0), seed: int = 0,
    gloss: float = 0.0, shininess: float = 1.0,
) -> FloatArray:
    """One :data:`MAT_COLS` row."""
    row = np.zeros(MAT_COLS, dtype=np.float64)
    row[M_FAMILY] = float(int(family))
    row[M_COLOR1 : M_COLOR1 + 3] = np.asarray(color1, dtype=np.float64)
    row[M_COLOR2 : M_COLOR2 + 3] = np.asarray(color2, dtype=np.float64)
    row[M_SCALE] = scale_m
    row[M_ANGLE] = angle_rad
    row[M_P : M_P + 4] = np.asarray(params, dtype=np.float64)
    row[M_SEED] = float(seed)
    row[M_GLOSS] = gloss
    row[M_SHINE] = shininess
    return row


def world_materials(planes: np.ndarray, static_prims: np.ndarray, dynamic_prims: np.ndarray) -> FloatArray:
    """The material table of the world's own look (``WORLD`` rows from the compiled arrays' colours,
    textures and periods; a period of 0 renders plain, as the ray caster does)."""
    rows = [material_row(Family.WORLD, p[2:5], scale_m=p[6] if p[6] > 0 else 1.0,
                         params=(p[5] if p[6] > 0 else 0.0, 0, 0, 0)) for p in np.asarray(planes)]
    for arr in (static_prims, dynamic_prims):
        for p in np.asarray(arr):
            scale = float(p[C_TEX_SCALE])
            tex = float(p[C_TEXTURE]) if scale > 0 else 0.0
            rows.append(material_row(Family.WORLD, p[C_COLOR : C_COLOR + 3], scale_m=scale if scale > 0 else 1.0,
                                     params=(tex, 0, 0, 0)))
    return np.stack(rows) if rows else np.zeros((0, MAT_COLS))


def world_environment(light: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """Lights and environment of :func:`sim.scene.light_array`'s row, as :func:`sim.raycast.render_rgbd` shades:
    ``ambient + (1 - ambient) max(0, n.l)`` times the light's colour, the fog of :data:`sim.raycast.FOG_START_M`."""
    lt = np.asarray(light, dtype=np.float64).reshape(7)
    amb, colour = float(lt[3]), lt[4:7]
    lights = np.zeros((1, LIGHT_COLS), dtype=np.float64)
    lights[0, L_KIND] = DIRECTIONAL
    lights[0, L_VEC : L_VEC + 3] = lt[0:3]
    lights[0, L_RGB : L_RGB + 3] = (1.0 - amb) * colour
    env = np.array([*(amb * colour), *SKY_RGB, FOG_START_M, FOG_LENGTH_M], dtype=np.float64)
    return lights, env


# ---- light colour ---------------------------------------------------------------------------------


def planck_xy(temperature_k: float) -> tuple[float, float]:
    """CIE 1931 chromaticity of a black body (Kang et al. 2002 cubic fit, 1667-25000 K)."""
    t = float(np.clip(temperature_k, 1667.0, 25000.0))
    if t <= 4000.0:
        x = -0.2661239e9 / t**3 - 0.2343589e6 / t**2 + 0.8776956e3 / t + 0.179910
    else:
        x = -3.0258469e9 / t**3 + 2.1070379e6 / t**2 + 0.2226347e3 / t + 0.240390
    if t <= 2222.0:
        y = -1.1063814 * x**3 - 1.34811020 * x**2 + 2.18555832 * x - 0.20219683
    elif t <= 4000.0:
        y = -0.9549476 * x**3 - 1.37418593 * x**2 + 2.09137015 * x - 0.16748867
    else:
        y = 3.0817580 * x**3 - 5.87338670 * x**2 + 3.75112997 * x - 0.37001483
    return x, y


_XYZ_TO_RGB = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])
_LUMA = np.array([0.2126, 0.7152, 0.0722])


def _xy_to_rgb(x: float, y: float) -> FloatArray:
    rgb = _XYZ_TO_RGB @ np.array([x / y, 1.0, (1.0 - x - y) / y])
    return np.asarray(np.clip(rgb, 0.0, None), dtype=np.float64)


_NEUTRAL = _xy_to_rgb(*planck_xy(6504.0))


def temperature_rgb(temperature_k: float) -> FloatArray:
    """Linear sRGB colour of a black body at ``temperature_k``, with 6504 K white and unit luminance
    (so a colour temperature changes the hue of a light, not its brightness)."""
    rgb = _xy_to_rgb(*planck_xy(temperature_k)) / _NEUTRAL
    return np.asarray(rgb / float(_LUMA @ rgb), dtype=np.float64)
