"""The ray caster's compiled kernels: ray-primitive intersections, shading and the nearest-obstacle distance,
walked over the grid of :mod:`sim.grid`. :mod:`sim.raycast` checks the arrays and calls them.

Inputs are the compiled arrays of :mod:`sim.scene` (primitive rows, the floor/ceiling plane rows
and the light row); frames are those of :mod:`flight.camera` (world ENU, z up; camera rays in the
camera's FLU frame with a forward component of exactly 1).

Why it is built this way:
* Speed. Every simulator step renders an 84x84 observation, so the caster is compiled with numba
  and walks a uniform 2D (x, y) grid (Amanatides-Woo DDA along the ray's horizontal projection)
  instead of testing every primitive. It stops as soon as the nearest hit is nearer than the exit
  of the current cell, and never walks past the floor/ceiling hit or ``max_range_m``; a mailbox
  skips primitives already tested by the ray and a padded AABB pre-test rejects most of the rest
  cheaply. People (``dynamic_prims``, re-posed every step) are not in the grid, so it never needs
  rebuilding: they are tested brute force, but binned per frame into horizontal direction sectors
  around the camera, so each ray only looks at the few people in its direction.
* Compiled-code layout. The per-pixel work is one flat kernel whose helpers take scalars only
  (numba-inlined): passing arrays to a helper per ray costs reference counting and a fat call,
  which made an earlier version several times slower.
* Exactness. Intersections are analytic (slabs in the box frame, cylinder side quadratic plus
  caps, sphere quadratic, horizontal planes) and the returned ``t`` is the parameter along the
  *unnormalised* world ray ``R @ ray``, i.e. the planar z-depth a Kinect-style sensor reports.
  The grid path calls the same intersection code as :func:`sim.raycast.render_depth_bruteforce` and finds the
  same nearest hit, so the two agree bit for bit (the tests check it).
* A camera that starts inside a primitive sees that primitive's inside (the exit hit), as a ray
  tracer would; collisions are the simulator's business, via :func:`sim.raycast.nearest_obstacle_distance`.
* One file, 840 lines, on purpose: the kernels are cached on disk (``cache=True``) and numba keys a cached
  kernel on its own source file only, so an intersection helper moved to another module could change without
  the cached ``render_kernel`` that inlined it being recompiled (numba PRs #8396 and #9563, "Extend cache
  invalidation to include changes in other files", were not merged as of numba 0.68).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.scene import (
    C_AABB_MAX,
    C_AABB_MIN,
    C_CENTER,
    C_COLOR,
    C_COS,
    C_HALF,
    C_SIN,
    C_TEX_SCALE,
    C_TEXTURE,
    C_TYPE,
    PrimType,
)
from sim.textures import texture_factor

FloatArray = npt.NDArray[np.float64]

SKY_RGB = (0.03, 0.035, 0.05)
"""Linear colour of a ray that hits nothing (a dark sky)."""
AABB_PAD_M = 1e-7
"""Growth of the bounding boxes in the ray pre-test, far above round-off and far below a pixel."""
N_SECTORS = 128
"""Horizontal direction sectors used to bin the people per frame (see ``_dyn_sectors``)."""
FOG_START_M = 8.0
"""Beyond this planar depth surfaces fade gently towards the sky colour (an RGB cue of distance)."""
FOG_LENGTH_M = 15.0
"""e-folding length of that fade (m): at 20 m a surface keeps ~45 % of its own colour."""

# Hit sources returned by the tracer.
SRC_NONE = 0
SRC_PLANE = 1
SRC_STATIC = 2
SRC_DYNAMIC = 3

_BOX = int(PrimType.BOX)
_CYL = int(PrimType.CYLINDER)
_SPH = int(PrimType.SPHERE)

# Column indices as plain ints for the compiled code.
_T = C_TYPE
_CX = C_CENTER
_HX = C_HALF
_CO = C_COS
_SI = C_SIN
_COL = C_COLOR
_TEX = C_TEXTURE
_TSC = C_TEX_SCALE
_AMIN = C_AABB_MIN
_AMAX = C_AABB_MAX

_INF = math.inf


def _srgb_lut(n: int = 16384) -> npt.NDArray[np.uint8]:
    """Linear [0, 1] (n steps) to 8-bit sRGB, so shading needs no per-pixel pow()."""
    c = np.linspace(0.0, 1.0, n)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.clip(np.round(s * 255.0), 0, 255).astype(np.uint8)


SRGB_LUT = _srgb_lut()
"""Linear [0, 1] to 8-bit sRGB, the ``lut`` argument of :func:`render_kernel`."""


# ---- ray vs primitive -----------------------------------------------------------------------
# Scalar-argument helpers only (see the module docstring). Each returns (t, face) with
# t = inf on a miss; t is the first non-negative crossing of the surface (the exit when the
# origin is inside). Box faces: 2 * axis + (1 if the + side else 0). Cylinder faces: 0 side,
# 1 top cap, 2 bottom cap. Sphere: 0.


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _hit_box(
    cx: float, cy: float, cz: float, hx: float, hy: float, hz: float, c: float, s: float,
    ox: float, oy: float, oz: float, dx: float, dy: float, dz: float,
) -> tuple[float, int]:  # fmt: skip
    """Slab test in the box frame (the box is rotated by yaw about z: cos c, sin s)."""
    rx = ox - cx
    ry = oy - cy
    lz = oz - cz
    lx = c * rx + s * ry
    ly = c * ry - s * rx
    ex = c * dx + s * dy
    ey = c * dy - s * dx
    tn = -_INF
    tf = _INF
    fn = -1
    ff = -1
    if ex != 0.0:
        inv = 1.0 / ex
        ta = (-hx - lx) * inv
        tb = (hx - lx) * inv
        if ex > 0.0:
            tn, fn, tf, ff = ta, 0, tb, 1
        else:
            tn, fn, tf, ff = tb, 1, ta, 0
    elif lx < -hx or lx > hx:
        return _INF, -1
    if ey != 0.0:
        inv = 1.0 / ey
        ta = (-hy - ly) * inv
        tb = (hy - ly) * inv
        if ey > 0.0:
            if ta > tn:
                tn, fn = ta, 2
            if tb < tf:
                tf, ff = tb, 3
        else:
            if tb > tn:
                tn, fn = tb, 3
            if ta < tf:
                tf, ff = ta, 2
    elif ly < -hy or ly > hy:
        return _INF, -1
    if dz != 0.0:
        inv = 1.0 / dz
        ta = (-hz - lz) * inv
        tb = (hz - lz) * inv
        if dz > 0.0:
            if ta > tn:
                tn, fn = ta, 4
            if tb < tf:
                tf, ff = tb, 5
        else:
            if tb > tn:
                tn, fn = tb, 5
            if ta < tf:
                tf, ff = ta, 4
    elif lz < -hz or lz > hz:
        return _INF, -1
    if tn > tf:
        return _INF, -1
    if tn >= 0.0:
        return tn, fn
    if tf >= 0.0:
        return tf, ff
    return _INF, -1


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _hit_cylinder(
    cx: float, cy: float, cz: float, r: float, hz: float,
    ox: float, oy: float, oz: float, dx: float, dy: float, dz: float,
) -> tuple[float, int]:  # fmt: skip
    """Vertical capped cylinder: the side's quadratic interval intersected with the z slab."""
    rx = ox - cx
    ry = oy - cy
    lz = oz - cz
    cc = rx * rx + ry * ry - r * r
    a = dx * dx + dy * dy
    tn = -_INF
    tf = _INF
    fn = -1
    ff = -1
    if a > 1e-30:
        b = rx * dx + ry * dy
        disc = b * b - a * cc
        if disc < 0.0:
            return _INF, -1
        sq = math.sqrt(disc)
        q = -(b + sq) if b >= 0.0 else -(b - sq)  # stable roots q / a and cc / q
        if q == 0.0:
            t1 = 0.0
            t2 = 0.0
        else:
            t1 = q / a
            t2 = cc / q
        if t1 > t2:
            t1, t2 = t2, t1
        tn, fn, tf, ff = t1, 0, t2, 0
    elif cc > 0.0:  # vertical ray outside the circle
        return _INF, -1
    if dz != 0.0:
        inv = 1.0 / dz
        ta = (-hz - lz) * inv
        tb = (hz - lz) * inv
        if dz > 0.0:
            if ta > tn:
                tn, fn = ta, 2
            if tb < tf:
                tf, ff = tb, 1
        else:
            if tb > tn:
                tn, fn = tb, 1
            if ta < tf:
                tf, ff = ta, 2
    elif lz < -hz or lz > hz:
        return _INF, -1
    if tn > tf:
        return _INF, -1
    if tn >= 0.0:
        return tn, fn
    if tf >= 0.0:
        return tf, ff
    return _INF, -1


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _hit_sphere(
    cx: float, cy: float, cz: float, r: float, ox: float, oy: float, oz: float, dx: float, dy: float, dz: float
) -> tuple[float, int]:
    """Sphere quadratic with the numerically stable root pair."""
    rx = ox - cx
    ry = oy - cy
    rz = oz - cz
    a = dx * dx + dy * dy + dz * dz
    b = rx * dx + ry * dy + rz * dz
    cc = rx * rx + ry * ry + rz * rz - r * r
    disc = b * b - a * cc
    if disc < 0.0 or a == 0.0:
        return _INF, -1
    sq = math.sqrt(disc)
    q = -(b + sq) if b >= 0.0 else -(b - sq)
    if q == 0.0:
        return 0.0, 0
    t1 = q / a
    t2 = cc / q
    if t1 > t2:
        t1, t2 = t2, t1
    if t1 >= 0.0:
        return t1, 0
    if t2 >= 0.0:
        return t2, 0
    return _INF, -1


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _hit_row(
    kind: float, cx: float, cy: float, cz: float, hx: float, hy: float, hz: float, c: float, s: float,
    ox: float, oy: float, oz: float, dx: float, dy: float, dz: float,
) -> tuple[float, int]:  # fmt: skip
    """Dispatch on the primitive type of a compiled row (passed as its scalars)."""
    if kind == _BOX:
        return _hit_box(cx, cy, cz, hx, hy, hz, c, s, ox, oy, oz, dx, dy, dz)
    if kind == _CYL:
        return _hit_cylinder(cx, cy, cz, hx, hz, ox, oy, oz, dx, dy, dz)
    if kind == _SPH:
        return _hit_sphere(cx, cy, cz, hx, ox, oy, oz, dx, dy, dz)
    return _INF, -1


@njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _aabb_entry(
    x0: float, y0: float, z0: float, x1: float, y1: float, z1: float,
    ox: float, oy: float, oz: float, ix: float, iy: float, iz: float, dx: float, dy: float, dz: float,
) -> float:  # fmt: skip
    """Entry t of the ray into an axis-aligned box grown by AABB_PAD_M (inf if it misses).

    ``ix, iy, iz`` are 1 / the direction components (unused where the component is 0). A cheap
    conservative pre-test: the exact hit of the primitive inside is never nearer than this.
    """
    tn = 0.0
    tf = _INF
    if dx != 0.0:
        ta = (x0 - AABB_PAD_M - ox) * ix
        tb = (x1 + AABB_PAD_M - ox) * ix
        tn = max(tn, min(ta, tb))
        tf = min(tf, max(ta, tb))
    elif ox < x0 - AABB_PAD_M or ox > x1 + AABB_PAD_M:
        return _INF
    if dy != 0.0:
        ta = (y0 - AABB_PAD_M - oy) * iy
        tb = (y1 + AABB_PAD_M - oy) * iy
        tn = max(tn, min(ta, tb))
        tf = min(tf, max(ta, tb))
    elif oy < y0 - AABB_PAD_M or oy > y1 + AABB_PAD_M:
        return _INF
    if dz != 0.0:
        ta = (z0 - AABB_PAD_M - oz) * iz
        tb = (z1 + AABB_PAD_M - oz) * iz
        tn = max(tn, min(ta, tb))
        tf = min(tf, max(ta, tb))
    elif oz < z0 - AABB_PAD_M or oz > z1 + AABB_PAD_M:
        return _INF
    return tn if tn <= tf else _INF


# ---- shading --------------------------------------------------------------------------------


@njit(cache=True, fastmath=False, error_model="numpy")
def _surface(
    kind: float, cx: float, cy: float, cz: float, hx: float, hy: float, hz: float, c: float, s: float,
    face: int, wx: float, wy: float, wz: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """Outward world normal and in-surface coordinates (m) at world point (wx, wy, wz) of a hit."""
    px = wx - cx
    py = wy - cy
    pz = wz - cz
    if kind == _BOX:
        lx = c * px + s * py
        ly = c * py - s * px
        axis = face // 2
        sign = 1.0 if (face & 1) == 1 else -1.0
        if axis == 0:
            return sign * c, sign * s, 0.0, ly + hy, pz + hz
        if axis == 1:
            return -sign * s, sign * c, 0.0, lx + hx, pz + hz
        return 0.0, 0.0, sign, lx + hx, ly + hy
    if kind == _CYL:
        if face == 0:
            rr = math.sqrt(px * px + py * py)
            if rr == 0.0:
                rr = 1.0
            return px / rr, py / rr, 0.0, math.atan2(py, px) * hx, pz + hz
        if face == 1:
            return 0.0, 0.0, 1.0, px, py
        return 0.0, 0.0, -1.0, px, py
    rr = math.sqrt(px * px + py * py + pz * pz)
    if rr == 0.0:
        return 0.0, 0.0, 1.0, 0.0, 0.0
    nx_ = px / rr
    ny_ = py / rr
    nz_ = pz / rr
    return nx_, ny_, nz_, math.atan2(ny_, nx_) * hx, math.asin(min(1.0, max(-1.0, nz_))) * hx


surface_point = _surface
"""Public name of the hit-surface helper, for other compiled shading code (:mod:`sim.appearance`)."""


@njit(cache=True, fastmath=False, error_model="numpy")
def _lambert(
    nx_: float, ny_: float, nz_: float, u: float, v: float, tex: int, scale: float,
    br: float, bg: float, bb: float, dx: float, dy: float, dz: float, t: float,
    l0: float, l1: float, l2: float, amb: float, lr: float, lg: float, lb: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Linear RGB: (ambient + (1 - ambient) max(0, n.l)) x light x texture x base, then fog."""
    if nx_ * dx + ny_ * dy + nz_ * dz > 0.0:  # seen from behind (inside a primitive, under a plane)
        nx_ = -nx_
        ny_ = -ny_
        nz_ = -nz_
    f = texture_factor(tex, u / scale, v / scale) if scale > 0.0 else 1.0
    lam = nx_ * l0 + ny_ * l1 + nz_ * l2
    if lam < 0.0:
        lam = 0.0
    k = f * (amb + (1.0 - amb) * lam)
    r = br * k * lr
    g = bg * k * lg
    b = bb * k * lb
    if t > FOG_START_M:
        w = math.exp(-(t - FOG_START_M) / FOG_LENGTH_M)
        r = r * w + SKY_RGB[0] * (1.0 - w)
        g = g * w + SKY_RGB[1] * (1.0 - w)
        b = b * w + SKY_RGB[2] * (1.0 - w)
    return r, g, b


@njit(cache=True, fastmath=False, error_model="numpy")
def _lut_index(x: float, n: int) -> int:
    """Index into an (n + 1)-entry linear-to-sRGB table, clamping to [0, 1]."""
    if not x > 0.0:
        return 0
    if x >= 1.0:
        return n
    return int(x * n + 0.5)


@njit(cache=True, fastmath=False, error_model="numpy")
def _pseudo_angle(x: float, y: float) -> float:
    """A cheap stand-in for atan2(y, x) in [0, 4): monotone in the angle (the "diamond angle")."""
    if y >= 0.0:
        if x >= 0.0:
            return y / (x + y) if x + y > 0.0 else 0.0
        return 1.0 - x / (y - x)
    if x < 0.0:
        return 2.0 - y / (-x - y)
    return 3.0 + x / (x - y)


@njit(cache=True, fastmath=False, error_model="numpy")
def _dyn_sectors(
    dyn: FloatArray, ox: float, oy: float
) -> tuple[FloatArray, npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Per frame: bin the dynamic rows by the horizontal directions (seen from the shared origin)
    in which their bounding circle lies, so a ray tests only the people in its direction sector.

    Returns (squared bounding radius per row, CSR start over N_SECTORS + 1 sectors, row ids).
    The extra last sector lists every row, for rays without a horizontal component. The sector
    ranges are padded by one on each side, so round-off never drops a row a ray could hit.
    """
    nd = dyn.shape[0]
    K = N_SECTORS
    r2 = np.empty(nd, dtype=np.float64)
    lo = np.empty(nd, dtype=np.int64)
    hi = np.empty(nd, dtype=np.int64)
    for k in range(nd):
        ahx = 0.5 * (dyn[k, _AMAX] - dyn[k, _AMIN])
        ahy = 0.5 * (dyn[k, _AMAX + 1] - dyn[k, _AMIN + 1])
        rad = math.sqrt(ahx * ahx + ahy * ahy) * (1.0 + 1e-9) + 1e-9
        r2[k] = rad * rad
        ex = dyn[k, _CX] - ox
        ey = dyn[k, _CX + 1] - oy
        d2 = ex * ex + ey * ey
        lo[k] = 0
        hi[k] = K - 1
        if d2 > rad * rad:
            dist = math.sqrt(d2)
            sa = rad / dist
            ca = math.sqrt(max(0.0, 1.0 - sa * sa))
            p0 = _pseudo_angle(ex * ca + ey * sa, ey * ca - ex * sa)
            p1 = _pseudo_angle(ex * ca - ey * sa, ey * ca + ex * sa)
            s0 = math.floor(p0 * (K / 4.0)) - 1
            s1 = math.floor(p1 * (K / 4.0)) + 1
            if p1 < p0:
                s1 += K
            if s1 - s0 + 1 < K:
                lo[k] = s0
                hi[k] = s1
    start = np.zeros(K + 2, dtype=np.int64)
    for k in range(nd):
        for sct in range(lo[k], hi[k] + 1):
            start[sct % K + 1] += 1
    start[K + 1] = nd
    for sct in range(K + 1):
        start[sct + 1] += start[sct]
    items = np.empty(start[K + 1], dtype=np.int64)
    fill = start[: K + 1].copy()
    for k in range(nd):
        for sct in range(lo[k], hi[k] + 1):
            m = sct % K
            items[fill[m]] = k
            fill[m] += 1
        items[fill[K]] = k
        fill[K] += 1
    return r2, start, items


# ---- the frame kernel -----------------------------------------------------------------------


@njit(cache=True, fastmath=False, error_model="numpy")
def render_kernel(
    prims: FloatArray,
    cell_start: npt.NDArray[np.int64],
    cell_items: npt.NDArray[np.int32],
    item_box: FloatArray,
    gx0: float,
    gy0: float,
    cs: float,
    nx: int,
    ny: int,
    use_grid: bool,
    dyn: FloatArray,
    planes: FloatArray,
    light: FloatArray,
    origin: FloatArray,
    rot: FloatArray,
    rays: FloatArray,
    max_range: float,
    want_rgb: bool,
    want_hits: bool,
    depth_out: npt.NDArray[np.float32],
    rgb_out: npt.NDArray[np.uint8],
    lut: npt.NDArray[np.uint8],
    hit_ids: npt.NDArray[np.int64],
    hit_geo: FloatArray,
) -> None:
    """Trace every pixel: planes, then people (their direction sector), then static rows (grid
    walk, or all of them when ``use_grid`` is false: the brute-force reference).

    Written as one flat function on purpose (see the module docstring).
    ``hit_ids`` (H, W, 3) receives (source, index, face) and ``hit_geo`` (H, W, 4) the raw t and
    the outward normal when ``want_hits``.
    """
    H = rays.shape[0]
    W = rays.shape[1]
    n_static = prims.shape[0]
    stamp = np.full(n_static, -1, dtype=np.int64)
    dyn_r2, sec_start, sec_items = _dyn_sectors(dyn, origin[0], origin[1])
    has_dyn = dyn.shape[0] > 0
    n_lut = lut.shape[0] - 1
    ox = origin[0]
    oy = origin[1]
    oz = origin[2]
    r00, r01, r02 = rot[0, 0], rot[0, 1], rot[0, 2]
    r10, r11, r12 = rot[1, 0], rot[1, 1], rot[1, 2]
    r20, r21, r22 = rot[2, 0], rot[2, 1], rot[2, 2]
    gx1 = gx0 + nx * cs
    gy1 = gy0 + ny * cs
    inv_cs = 1.0 / cs
    # Per-frame DDA constants for an origin inside the grid: its cell, and the offsets from the
    # origin to that cell's borders and to the grid's borders.
    inside = gx0 <= ox < gx1 and gy0 <= oy < gy1
    ix_o = min(max(math.floor((ox - gx0) * inv_cs), 0), nx - 1)
    iy_o = min(max(math.floor((oy - gy0) * inv_cs), 0), ny - 1)
    bx_lo = gx0 + ix_o * cs - ox
    bx_hi = gx0 + (ix_o + 1) * cs - ox
    by_lo = gy0 + iy_o * cs - oy
    by_hi = gy0 + (iy_o + 1) * cs - oy
    ex_lo = gx0 - ox
    ex_hi = gx1 - ox
    ey_lo = gy0 - oy
    ey_hi = gy1 - oy
    # Colour sees past the depth range (a camera does); depth is clipped to max_range either way.
    t_limit = _INF if (want_rgb or want_hits) else max_range
    for row in range(H):
        for col in range(W):
            ray_id = row * W + col
            cx = rays[row, col, 0]
            cy = rays[row, col, 1]
            cz = rays[row, col, 2]
            dx = r00 * cx + r01 * cy + r02 * cz
            dy = r10 * cx + r11 * cy + r12 * cz
            dz = r20 * cx + r21 * cy + r22 * cz
            best_t = _INF
            src = SRC_NONE
            idx = -1
            face = -1
            # Floor and ceiling first: they bound how far the grid walk has to go.
            if dz != 0.0:
                for k in range(planes.shape[0]):
                    t = (planes[k, 0] - oz) / dz
                    if 0.0 <= t < best_t:
                        best_t = t
                        src = SRC_PLANE
                        idx = k
                        face = 0
            # People: the rows binned in this ray's direction sector, behind a bounding-circle reject.
            a2 = dx * dx + dy * dy
            sct = N_SECTORS
            if has_dyn and a2 > 0.0:
                sct = min(math.floor(_pseudo_angle(dx, dy) * (N_SECTORS / 4.0)), N_SECTORS - 1)
            for j in range(sec_start[sct], sec_start[sct + 1]):
                k = sec_items[j]
                ex = dyn[k, _CX] - ox
                ey = dyn[k, _CX + 1] - oy
                cr = ex * dy - ey * dx
                if cr * cr > dyn_r2[k] * a2:
                    continue
                t, f = _hit_row(
                    dyn[k, _T], dyn[k, _CX], dyn[k, _CX + 1], dyn[k, _CX + 2], dyn[k, _HX],
                    dyn[k, _HX + 1], dyn[k, _HX + 2], dyn[k, _CO], dyn[k, _SI], ox, oy, oz, dx, dy, dz,
                )  # fmt: skip
                if t < best_t:
                    best_t = t
                    src = SRC_DYNAMIC
                    idx = k
                    face = f
            inv_x = 1.0 / dx if dx != 0.0 else 0.0
            inv_y = 1.0 / dy if dy != 0.0 else 0.0
            inv_z = 1.0 / dz if dz != 0.0 else 0.0
            if n_static > 0 and not use_grid:
                for k in range(n_static):
                    if (
                        _aabb_entry(
                            prims[k, _AMIN], prims[k, _AMIN + 1], prims[k, _AMIN + 2], prims[k, _AMAX],
                            prims[k, _AMAX + 1], prims[k, _AMAX + 2], ox, oy, oz, inv_x, inv_y, inv_z, dx, dy, dz,
                        )
                        >= best_t
                    ):  # fmt: skip
                        continue
                    t, f = _hit_row(
                        prims[k, _T], prims[k, _CX], prims[k, _CX + 1], prims[k, _CX + 2], prims[k, _HX],
                        prims[k, _HX + 1], prims[k, _HX + 2], prims[k, _CO], prims[k, _SI],
                        ox, oy, oz, dx, dy, dz,
                    )  # fmt: skip
                    if t < best_t:
                        best_t = t
                        src = SRC_STATIC
                        idx = k
                        face = f
            walk = n_static > 0 and use_grid
            t1 = min(best_t, t_limit)
            if walk and inside:
                # Origin inside the grid (the usual case): start cell and borders are per frame.
                ix = ix_o
                iy = iy_o
                if dx > 0.0:
                    step_x = 1
                    tmax_x = bx_hi * inv_x
                    tdel_x = cs * inv_x
                    t1 = min(t1, ex_hi * inv_x)
                elif dx < 0.0:
                    step_x = -1
                    tmax_x = bx_lo * inv_x
                    tdel_x = -cs * inv_x
                    t1 = min(t1, ex_lo * inv_x)
                else:
                    step_x = 0
                    tmax_x = _INF
                    tdel_x = 0.0
                if dy > 0.0:
                    step_y = 1
                    tmax_y = by_hi * inv_y
                    tdel_y = cs * inv_y
                    t1 = min(t1, ey_hi * inv_y)
                elif dy < 0.0:
                    step_y = -1
                    tmax_y = by_lo * inv_y
                    tdel_y = -cs * inv_y
                    t1 = min(t1, ey_lo * inv_y)
                else:
                    step_y = 0
                    tmax_y = _INF
                    tdel_y = 0.0
            elif walk:
                # Origin outside: clip the horizontal projection to the grid rectangle first.
                t0 = 0.0
                if dx != 0.0:
                    ta = (gx0 - ox) * inv_x
                    tb = (gx1 - ox) * inv_x
                    if ta > tb:
                        ta, tb = tb, ta
                    t0 = max(t0, ta)
                    t1 = min(t1, tb)
                elif ox < gx0 or ox > gx1:
                    walk = False
                if dy != 0.0:
                    ta = (gy0 - oy) * inv_y
                    tb = (gy1 - oy) * inv_y
                    if ta > tb:
                        ta, tb = tb, ta
                    t0 = max(t0, ta)
                    t1 = min(t1, tb)
                elif oy < gy0 or oy > gy1:
                    walk = False
                if t0 > t1:
                    walk = False
                ix = min(max(math.floor((ox + t0 * dx - gx0) * inv_cs), 0), nx - 1)
                iy = min(max(math.floor((oy + t0 * dy - gy0) * inv_cs), 0), ny - 1)
                # Per axis: the t of the next cell border, the t between borders, and the index step.
                if dx > 0.0:
                    step_x = 1
                    tmax_x = (gx0 + (ix + 1) * cs - ox) * inv_x
                    tdel_x = cs * inv_x
                elif dx < 0.0:
                    step_x = -1
                    tmax_x = (gx0 + ix * cs - ox) * inv_x
                    tdel_x = -cs * inv_x
                else:
                    step_x = 0
                    tmax_x = _INF
                    tdel_x = 0.0
                if dy > 0.0:
                    step_y = 1
                    tmax_y = (gy0 + (iy + 1) * cs - oy) * inv_y
                    tdel_y = cs * inv_y
                elif dy < 0.0:
                    step_y = -1
                    tmax_y = (gy0 + iy * cs - oy) * inv_y
                    tdel_y = -cs * inv_y
                else:
                    step_y = 0
                    tmax_y = _INF
                    tdel_y = 0.0
            else:
                ix = iy = step_x = step_y = 0
                tmax_x = tmax_y = tdel_x = tdel_y = _INF
            if walk:
                while True:
                    cell = iy * nx + ix
                    for j in range(cell_start[cell], cell_start[cell + 1]):
                        k = cell_items[j]
                        if stamp[k] == ray_id:
                            continue
                        stamp[k] = ray_id
                        if (
                            _aabb_entry(
                                item_box[j, 0], item_box[j, 1], item_box[j, 2], item_box[j, 3],
                                item_box[j, 4], item_box[j, 5], ox, oy, oz, inv_x, inv_y, inv_z, dx, dy, dz,
                            )
                            >= best_t
                        ):  # fmt: skip
                            continue
                        t, f = _hit_row(
                            prims[k, _T], prims[k, _CX], prims[k, _CX + 1], prims[k, _CX + 2], prims[k, _HX],
                            prims[k, _HX + 1], prims[k, _HX + 2], prims[k, _CO], prims[k, _SI],
                            ox, oy, oz, dx, dy, dz,
                        )  # fmt: skip
                        if t < best_t:
                            best_t = t
                            src = SRC_STATIC
                            idx = k
                            face = f
                    go_x = tmax_x < tmax_y
                    t_exit = tmax_x if go_x else tmax_y
                    if best_t <= t_exit or t_exit >= t1:
                        break
                    ix = ix + step_x if go_x else ix
                    iy = iy if go_x else iy + step_y
                    tmax_x = tmax_x + tdel_x if go_x else tmax_x
                    tmax_y = tmax_y if go_x else tmax_y + tdel_y
                    if ix < 0 or ix >= nx or iy < 0 or iy >= ny:
                        break
            depth_out[row, col] = best_t if best_t <= max_range else _INF
            if not (want_rgb or want_hits):
                continue
            # Surface at the hit: normal, texture coordinates and material.
            n0 = 0.0
            n1 = 0.0
            n2 = 0.0
            u = 0.0
            v = 0.0
            tex = 0
            scale = 1.0
            br = SKY_RGB[0]
            bg = SKY_RGB[1]
            bb = SKY_RGB[2]
            wx = ox + best_t * dx
            wy = oy + best_t * dy
            wz = oz + best_t * dz
            if src == SRC_PLANE:
                n2 = planes[idx, 1]
                u = wx
                v = wy
                br = planes[idx, 2]
                bg = planes[idx, 3]
                bb = planes[idx, 4]
                tex = int(planes[idx, 5])
                scale = planes[idx, 6]
            elif src == SRC_STATIC:
                n0, n1, n2, u, v = _surface(
                    prims[idx, _T], prims[idx, _CX], prims[idx, _CX + 1], prims[idx, _CX + 2], prims[idx, _HX],
                    prims[idx, _HX + 1], prims[idx, _HX + 2], prims[idx, _CO], prims[idx, _SI],
                    face, wx, wy, wz,
                )  # fmt: skip
                br = prims[idx, _COL]
                bg = prims[idx, _COL + 1]
                bb = prims[idx, _COL + 2]
                tex = int(prims[idx, _TEX])
                scale = prims[idx, _TSC]
            elif src == SRC_DYNAMIC:
                n0, n1, n2, u, v = _surface(
                    dyn[idx, _T], dyn[idx, _CX], dyn[idx, _CX + 1], dyn[idx, _CX + 2], dyn[idx, _HX],
                    dyn[idx, _HX + 1], dyn[idx, _HX + 2], dyn[idx, _CO], dyn[idx, _SI],
                    face, wx, wy, wz,
                )  # fmt: skip
                br = dyn[idx, _COL]
                bg = dyn[idx, _COL + 1]
                bb = dyn[idx, _COL + 2]
                tex = int(dyn[idx, _TEX])
                scale = dyn[idx, _TSC]
            if want_hits:
                hit_ids[row, col, 0] = src
                hit_ids[row, col, 1] = idx
                hit_ids[row, col, 2] = face
                hit_geo[row, col, 0] = best_t
                hit_geo[row, col, 1] = n0
                hit_geo[row, col, 2] = n1
                hit_geo[row, col, 3] = n2
            if want_rgb:
                if src == SRC_NONE:
                    rr, gg, bl = br, bg, bb
                else:
                    rr, gg, bl = _lambert(
                        n0, n1, n2, u, v, tex, scale, br, bg, bb, dx, dy, dz, best_t,
                        light[0], light[1], light[2], light[3], light[4], light[5], light[6],
                    )  # fmt: skip
                rgb_out[row, col, 0] = lut[_lut_index(rr, n_lut)]
                rgb_out[row, col, 1] = lut[_lut_index(gg, n_lut)]
                rgb_out[row, col, 2] = lut[_lut_index(bl, n_lut)]


# ---- distance to the nearest obstacle -------------------------------------------------------


@njit(cache=True, fastmath=False, error_model="numpy")
def _prim_distance(
    kind: float, cx: float, cy: float, cz: float, hx: float, hy: float, hz: float, c: float, s: float,
    x: float, y: float, z: float,
) -> float:  # fmt: skip
    """Distance from a point to a primitive's surface, 0 inside (exact for all three types)."""
    px = x - cx
    py = y - cy
    pz = z - cz
    if kind == _BOX:
        qx = max(abs(c * px + s * py) - hx, 0.0)
        qy = max(abs(c * py - s * px) - hy, 0.0)
        qz = max(abs(pz) - hz, 0.0)
        return math.sqrt(qx * qx + qy * qy + qz * qz)
    if kind == _CYL:
        dr = max(math.sqrt(px * px + py * py) - hx, 0.0)
        dz = max(abs(pz) - hz, 0.0)
        return math.sqrt(dr * dr + dz * dz)
    if kind == _SPH:
        return max(math.sqrt(px * px + py * py + pz * pz) - hx, 0.0)
    return _INF


@njit(cache=True, fastmath=False, error_model="numpy")
def _nearest_in(P: FloatArray, x: float, y: float, z: float, best: float) -> float:
    """min(best, distance to the rows of P), skipping rows whose AABB gap cannot beat best."""
    for i in range(P.shape[0]):
        gx = max(P[i, _AMIN] - x, x - P[i, _AMAX], 0.0)
        gy = max(P[i, _AMIN + 1] - y, y - P[i, _AMAX + 1], 0.0)
        gz = max(P[i, _AMIN + 2] - z, z - P[i, _AMAX + 2], 0.0)
        if gx * gx + gy * gy + gz * gz >= best * best:
            continue
        d = _prim_distance(
            P[i, _T], P[i, _CX], P[i, _CX + 1], P[i, _CX + 2], P[i, _HX], P[i, _HX + 1], P[i, _HX + 2],
            P[i, _CO], P[i, _SI], x, y, z,
        )  # fmt: skip
        if d < best:
            best = d
            if best <= 0.0:
                return 0.0
    return best


@njit(cache=True, fastmath=False, error_model="numpy")
def nearest_kernel(prims: FloatArray, dyn: FloatArray, x: float, y: float, z: float) -> float:
    best = _nearest_in(dyn, x, y, z, _INF)
    if best <= 0.0:
        return 0.0
    return _nearest_in(prims, x, y, z, best)
