"""Procedural surface textures, compiled with numba for the ray caster.

Each texture maps surface coordinates ``(u, v)`` (metres divided by the texture period, so one
unit is one pattern period) to a brightness factor of roughly 0.6..1.1 that multiplies the base
colour. The patterns exist to give a monocular policy texture, parallax and scale cues; the ids
are :class:`sim.scene.Texture`. Unknown ids render plain (factor 1) rather than failing, so a
newer world file still draws.
"""

from __future__ import annotations

import math

from numba import njit

from sim.scene import Texture

# plain ints (numba compiles them as constants); the ids are defined once, by sim.scene.Texture
PLAIN = int(Texture.PLAIN)
CHECKER = int(Texture.CHECKER)
STRIPES = int(Texture.STRIPES)
BRICK = int(Texture.BRICK)
NOISE = int(Texture.NOISE)
WOOD = int(Texture.WOOD)
TILES = int(Texture.TILES)
MARBLE = int(Texture.MARBLE)
DOTS = int(Texture.DOTS)
WAVES = int(Texture.WAVES)
HEX = int(Texture.HEX)

_TWO_PI = 2.0 * math.pi


@njit(cache=True, fastmath=False)
def hash2(i: int, j: int) -> float:
    """A repeatable pseudo-random value in [0, 1) for the integer lattice point (i, j)."""
    h = (i * 374761393 + j * 668265263) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    h = h ^ (h >> 16)
    return h / 4294967296.0


@njit(cache=True, fastmath=False)
def value_noise(u: float, v: float) -> float:
    """Smooth value noise in [0, 1): bilinear blend of lattice hashes with a smoothstep fade."""
    fi = math.floor(u)
    fj = math.floor(v)
    i = int(fi)
    j = int(fj)
    fu = u - fi
    fv = v - fj
    su = fu * fu * (3.0 - 2.0 * fu)
    sv = fv * fv * (3.0 - 2.0 * fv)
    a = hash2(i, j)
    b = hash2(i + 1, j)
    c = hash2(i, j + 1)
    d = hash2(i + 1, j + 1)
    top = a + (b - a) * su
    bot = c + (d - c) * su
    return top + (bot - top) * sv


@njit(cache=True, fastmath=False)
def fbm2(u: float, v: float) -> float:
    """Two octaves of value noise, in [0, 1)."""
    return (value_noise(u, v) + 0.5 * value_noise(2.0 * u + 5.3, 2.0 * v + 1.7)) / 1.5


@njit(cache=True, fastmath=False)
def _frac(x: float) -> float:
    return x - math.floor(x)


@njit(cache=True, fastmath=False)
def texture_factor(tex: int, u: float, v: float) -> float:
    """Brightness factor (about 0.6..1.1) of texture ``tex`` at surface coordinates (u, v)."""
    if tex == PLAIN:
        return 1.0
    if tex == CHECKER:
        k = math.floor(u) + math.floor(v)
        return 1.05 if (k & 1) == 0 else 0.7
    if tex == STRIPES:
        return 1.05 if _frac(u) < 0.5 else 0.7
    if tex == BRICK:
        vv = 2.0 * v  # bricks are half a period tall and one period long
        row = math.floor(vv)
        uu = u + 0.5 * (int(row) & 1)
        if _frac(uu) < 0.05 or _frac(vv) < 0.1:
            return 0.6
        return 0.85 + 0.2 * hash2(math.floor(uu), int(row))
    if tex == NOISE:
        return 0.6 + 0.5 * fbm2(2.0 * u, 2.0 * v)
    if tex == WOOD:
        ring = _frac(3.0 * math.sqrt(u * u + 0.04 * v * v) + 0.8 * value_noise(1.5 * u, 1.5 * v))
        return 0.65 + 0.4 * ring * ring
    if tex == TILES:
        if _frac(u) < 0.04 or _frac(v) < 0.04:
            return 0.6
        return 0.85 + 0.2 * hash2(math.floor(u), math.floor(v))
    if tex == MARBLE:
        return 0.83 + 0.25 * math.sin(_TWO_PI * (u + 2.0 * fbm2(2.0 * u, 2.0 * v)))
    if tex == DOTS:
        du = _frac(u) - 0.5
        dv = _frac(v) - 0.5
        return 0.65 if du * du + dv * dv < 0.09 else 1.05
    if tex == WAVES:
        return 0.85 + 0.25 * math.sin(_TWO_PI * (v + 0.3 * math.sin(_TWO_PI * u)))
    if tex == HEX:
        # Hexagonal cells on the lattice (1, sqrt 3): pick the nearer of the two offset lattices.
        sy = 1.7320508075688772
        ax = u - math.floor(u) - 0.5
        ay = v - sy * math.floor(v / sy) - 0.5 * sy
        bu = u - 0.5
        bv = v - 0.5 * sy
        bx = bu - math.floor(bu) - 0.5
        by = bv - sy * math.floor(bv / sy) - 0.5 * sy
        if ax * ax + ay * ay < bx * bx + by * by:
            gx, gy = abs(ax), abs(ay)
        else:
            gx, gy = abs(bx), abs(by)
        edge = max(gx * 0.5 + gy * 0.8660254037844386, gx)
        return 0.6 if edge > 0.45 else 1.02
    return 1.0
