"""Compiled (numba) per-path kernels of the shooter: emission, one wavefront step, and the
wavefront's compaction.

The numpy version of a step spent 90 % of a pass in array bookkeeping (a gather and a
scatter per quantity and per case, BENCHMARKS.md "Shooter profile"); `step` does the same
work path by path, all of a path's step (free flight, medium, surface, roulette) in one
sweep over a range [lo, hi) of the wavefront, without temporaries. The kernels hold no GIL
(`nogil`), so ranges of one step run on several threads, and keep no reference counts
(`_jit`), so those threads share no counters.

Each kernel reproduces, per path, the numpy formulas of `shoot/media.py` (free flight, the
one-sample spectral MIS weights), `shoot/phase.py` (HG sampling, Duff et al.'s basis) and
`shoot/surfaces.py` (diffuse, mirror, Fresnel dielectric), which stay the documented
reference and are unit-tested on their own (on the bundled scenes and from the same
numbers, the kernels gave the same events as the numpy step, with values within a few
ulps: libm against numpy's own exp and log). `medium_across` mirrors
`PreparedScene.medium_across` (tested against it); `emit` does the per-path arithmetic of
the numpy emission it replaced, in the same order (the same starts, bit for bit, on the
bundled scenes).

With adaptive beam widths (render.beam_width), each path also carries its photon
differentials (shoot/differentials.py): `step` turns them into its beams' widths, and
carries them to the surface and through it by Igehy's (1999) rules: transfer,
mirror reflection and refraction at the (planar) triangle. A medium collision or a diffuse
bounce ends them (`coherent` false): they belong to the new random numbers and lose meaning
(docs/theory.md §7), so the path's later beams take the fixed radius r_1.

Everything a range writes is indexed by path (or by the range's own slice of an output),
each path draws from its own stream (`rng.path_stream`), and the energy ledger is summed per
fixed-size block of paths (LEDGER_BLOCK), so the result never depends on how a step is cut
into ranges, or on how many threads ran them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from beamviz.beams import BEAM_KEPT, BEAM_NONFINITE, beam_verdict
from beamviz.numerics import ISOTROPIC_G
from beamviz.scene.prepare import (
    DIELECTRIC,
    DIFFUSE,
    LIGHT_DIRECTIONAL,
    LIGHT_POINT,
    LIGHT_SPOT,
    MIRROR,
    NULL,
    VACUUM,
)
from beamviz.shoot.media import EXP_LIMIT, slab_span
from beamviz.shoot.rng import path_exponential, path_stream, path_uniform
from beamviz.shoot.tracking import track_path

MISS = -1  # beamviz.raycast.MISS (not imported: raycast pulls in Embree)
TWO_PI = 2.0 * np.pi

# Path states within a step: after `_medium_path` ESCAPED, COLLIDED (a medium collision),
# CRACKED (left its medium through a crack) or AT_SURFACE; after `_surface_path` a surface
# hit is COLLIDED (a scattering event) or CROSSED_NULL (an invisible boundary crossed).
ESCAPED, COLLIDED, CRACKED, AT_SURFACE, CROSSED_NULL = 0, 1, 2, 3, 4
# Rows of a block's ledger (per channel); rows 5-9 hold their rounding errors (`_book`).
L_MEDIUM, L_SURFACE, L_ESCAPED, L_TRUNCATED, L_ROULETTE = 0, 1, 2, 3, 4
# Paths of a step per row of its energy ledger: path i books into row i // LEDGER_BLOCK, so
# the sums do not depend on how the step is cut into ranges, as long as no two ranges share
# a block (the ranges of a step start at multiples of it).
LEDGER_BLOCK = 256

# Compiled without numba's runtime (`_nrt=False`, as register_jitable's docs show): the
# kernels allocate nothing, and with it every array handed to a helper costs two atomic
# reference counts per call, counters the threads share: a fifth of a step's time on one
# thread (BENCHMARKS.md, "Reference counts in the step").
_jit = numba.njit(cache=True, nogil=True, error_model="numpy", _nrt=False)


@_jit
def _neumaier(total, error, x):
    """(total + x, the running error of the sum) of Neumaier's compensated summation."""
    new = total + x
    if abs(total) >= abs(x):
        return new, error + ((total - new) + x)
    return new, error + ((x - new) + total)


@_jit
def _book(ledger, block, row, c, x):
    """ledger[block, row, c] += x, compensated (Neumaier): ledger[block, row + 5, c] holds the
    running error, so a block's sum is as exact as numpy's pairwise one."""
    ledger[block, row, c], ledger[block, row + 5, c] = _neumaier(
        ledger[block, row, c], ledger[block, row + 5, c], x)


@_jit
def _basis(n0, n1, n2):
    """Duff et al. 2017 orthonormal basis (t, s) of unit n, as `phase.orthonormal_basis`."""
    sign = 1.0 if n2 >= 0 else -1.0
    a = -1.0 / (sign + n2)
    b = n0 * n1 * a
    return (1.0 + sign * n0 ** 2 * a, sign * b, -sign * n0), (b, sign + n1 ** 2 * a, -n1)


@_jit
def _around(a0, a1, a2, cos, phi):
    """The unit direction at polar cosine `cos`, azimuth `phi` about (a0, a1, a2)."""
    sin = math.sqrt(max(0.0, 1.0 - cos * cos))
    t, s = _basis(a0, a1, a2)
    x = sin * math.cos(phi)
    y = sin * math.sin(phi)
    return (t[0] * x + s[0] * y + a0 * cos, t[1] * x + s[1] * y + a1 * cos,
            t[2] * x + s[2] * y + a2 * cos)


@_jit
def _hg_cos(g, u):
    if abs(g) < ISOTROPIC_G:
        cos = 1.0 - 2.0 * u
    else:
        s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u)
        cos = (1.0 + g * g - s * s) / (2.0 * g)
    return min(max(cos, -1.0), 1.0)


@_jit
def _box_exit(near, far):
    """`media.box_exit` of the (near, far) span the three `media.slab_span` left."""
    return far if near <= 0.0 and far >= 0.0 else 0.0


@_jit
def _relative_exp(s_c, s_lam, d, scale):
    """One term of `_mean_relative_exp`."""
    diff = (s_c - s_lam) * d
    if math.isnan(diff):
        diff = 0.0
    return scale * math.exp(-min(max(diff, -EXP_LIMIT), EXP_LIMIT))


@_jit
def _mean_relative_exp(sigma_t, m, d, weighted, lam):
    """mean_c scale_c exp(-(σt_c - σt_λ) d), as `media._mean_relative_exp`, with σt that of
    medium m and scale_c = σt_c where `weighted`, else 1."""
    s0, s1, s2 = sigma_t[m, 0], sigma_t[m, 1], sigma_t[m, 2]
    s_lam = sigma_t[m, lam]
    total = 0.0
    total += _relative_exp(s0, s_lam, d, s0 if weighted else 1.0)
    total += _relative_exp(s1, s_lam, d, s1 if weighted else 1.0)
    total += _relative_exp(s2, s_lam, d, s2 if weighted else 1.0)
    return total / 3.0


@_jit
def _width(diff, i, d0, d1, d2, v, width_min, width_max):
    """The clamped width at v of the footprint of path i's differentials about unit
    direction (d0, d1, d2): √(|D · (a × b)| / π), a = dP_u + v dD_u, b = dP_v + v dD_v
    (shoot/differentials.py)."""
    a0, a1, a2 = (diff[i, 0] + v * diff[i, 6], diff[i, 1] + v * diff[i, 7],
                  diff[i, 2] + v * diff[i, 8])
    b0, b1, b2 = (diff[i, 3] + v * diff[i, 9], diff[i, 4] + v * diff[i, 10],
                  diff[i, 5] + v * diff[i, 11])
    area = abs(d0 * (a1 * b2 - a2 * b1) + d1 * (a2 * b0 - a0 * b2) + d2 * (a0 * b1 - a1 * b0))
    return min(max(math.sqrt(area / math.pi), width_min), width_max)


@_jit
def _transfer(diff, i, t, d0, d1, d2, n0, n1, n2):
    """Igehy's transfer of path i's position differentials over distance t along unit D to
    the plane of normal N: dP' = dP + t dD + dt D, dt = -(dP + t dD)·N / (D·N)."""
    dn = d0 * n0 + d1 * n1 + d2 * n2
    for k in (0, 3):
        for c in range(3):
            diff[i, k + c] += t * diff[i, k + 6 + c]
        dt = -(diff[i, k] * n0 + diff[i, k + 1] * n1 + diff[i, k + 2] * n2) / dn
        diff[i, k] += dt * d0
        diff[i, k + 1] += dt * d1
        diff[i, k + 2] += dt * d2


@_jit
def _reflect_differentials(diff, i, n0, n1, n2):
    """Igehy's reflection at a plane (∂N = 0): dR = dD - 2 (dD·N) N."""
    for k in (6, 9):
        dot = diff[i, k] * n0 + diff[i, k + 1] * n1 + diff[i, k + 2] * n2
        diff[i, k] -= 2.0 * dot * n0
        diff[i, k + 1] -= 2.0 * dot * n1
        diff[i, k + 2] -= 2.0 * dot * n2


@_jit
def _refract_differentials(diff, i, eta, cos_i, cos_t, e0, e1, e2):
    """Igehy's refraction at a plane (∂N = 0) for T = ηD - μN with N = e facing the
    arriving path (D·N = -cos_i, T·N = -cos_t): dT = η dD - dμ N,
    dμ = (η - η² (D·N)/(T·N)) (dD·N)."""
    scale = eta - eta * eta * cos_i / cos_t
    for k in (6, 9):
        dmu = scale * (diff[i, k] * e0 + diff[i, k + 1] * e1 + diff[i, k + 2] * e2)
        diff[i, k] = eta * diff[i, k] - dmu * e0
        diff[i, k + 1] = eta * diff[i, k + 1] - dmu * e1
        diff[i, k + 2] = eta * diff[i, k + 2] - dmu * e2


@_jit
def emit(lo, hi, choice_u, u, kind, position, direction, cos_max, aperture_radius, light_power,
         prob, cdf, light_medium, which, origin, dirs, power, medium):
    """Light path i in [lo, hi) starts at light `which[i]`, the first whose cumulative
    probability `cdf` exceeds choice_u[i] (`lights.sample_emission`, whose random numbers
    these are: choice_u (N,), u (N, 3)): a point light uniformly over the sphere, a spot
    light uniformly in solid angle inside its cone, a directional light on its aperture
    disk; power Φ / (p_light · N)."""
    n = len(which)
    for i in range(lo, hi):
        w = np.searchsorted(cdf, choice_u[i], side="right")
        which[i] = w
        k = kind[w]
        for c in range(3):
            origin[i, c] = position[w, c]
            power[i, c] = light_power[w, c] / (prob[w] * n)
        medium[i] = light_medium[w]
        if k == LIGHT_POINT:
            dirs[i, 0], dirs[i, 1], dirs[i, 2] = _around(0.0, 0.0, 1.0, 1.0 - 2.0 * u[i, 0],
                                                         TWO_PI * u[i, 1])
        elif k == LIGHT_SPOT:
            cos = 1.0 - u[i, 0] * (1.0 - cos_max[w])
            dirs[i, 0], dirs[i, 1], dirs[i, 2] = _around(direction[w, 0], direction[w, 1],
                                                         direction[w, 2], cos, TWO_PI * u[i, 1])
        elif k == LIGHT_DIRECTIONAL:
            a0, a1, a2 = direction[w, 0], direction[w, 1], direction[w, 2]
            t, s = _basis(a0, a1, a2)
            radius = aperture_radius[w] * math.sqrt(u[i, 0])
            phi = TWO_PI * u[i, 1]
            x = radius * math.cos(phi)
            y = radius * math.sin(phi)
            for c in range(3):
                origin[i, c] = origin[i, c] + (t[c] * x + s[c] * y)
            dirs[i, 0], dirs[i, 1], dirs[i, 2] = a0, a1, a2


@_jit
def _corners(triangles, vertex_normal, k):
    """Triangle k's corners (x0, y0, z0, x1, ..., z2) and vertex normals, as 18 scalars."""
    return (triangles[k, 0, 0], triangles[k, 0, 1], triangles[k, 0, 2],
            triangles[k, 1, 0], triangles[k, 1, 1], triangles[k, 1, 2],
            triangles[k, 2, 0], triangles[k, 2, 1], triangles[k, 2, 2],
            vertex_normal[k, 0, 0], vertex_normal[k, 0, 1], vertex_normal[k, 0, 2],
            vertex_normal[k, 1, 0], vertex_normal[k, 1, 1], vertex_normal[k, 1, 2],
            vertex_normal[k, 2, 0], vertex_normal[k, 2, 1], vertex_normal[k, 2, 2])


@_jit
def _shading_normal(corners, p0, p1, p2, n0, n1, n2):
    """The shading normal at point p of the triangle of `corners` (`_corners`) and
    geometric normal n, as `geometry.interpolate_normals` (clipped barycentric weights, the
    geometric normal where the mix is not on its side)."""
    (a0, a1, a2, b0, b1, b2, q0, q1, q2,
     c00, c01, c02, c10, c11, c12, c20, c21, c22) = corners
    if c00 == c10 == c20 and c01 == c11 == c21 and c02 == c12 == c22:
        if c00 * n0 + c01 * n1 + c02 * n2 <= 0:
            return n0, n1, n2
        return c00, c01, c02
    e10, e11, e12 = b0 - a0, b1 - a1, b2 - a2
    e20, e21, e22 = q0 - a0, q1 - a1, q2 - a2
    v0, v1, v2 = p0 - a0, p1 - a1, p2 - a2
    d00 = e10 * e10 + e11 * e11 + e12 * e12
    d01 = e10 * e20 + e11 * e21 + e12 * e22
    d11 = e20 * e20 + e21 * e21 + e22 * e22
    d20 = v0 * e10 + v1 * e11 + v2 * e12
    d21 = v0 * e20 + v1 * e21 + v2 * e22
    denom = d00 * d11 - d01 * d01
    w1 = max((d11 * d20 - d01 * d21) / denom, 0.0)
    w2 = max((d00 * d21 - d01 * d20) / denom, 0.0)
    w0 = max(1.0 - w1 - w2, 0.0)
    m0 = w0 * c00 + w1 * c10 + w2 * c20
    m1 = w0 * c01 + w1 * c11 + w2 * c21
    m2 = w0 * c02 + w1 * c12 + w2 * c22
    if m0 * n0 + m1 * n1 + m2 * n2 <= 0:
        return n0, n1, n2
    length = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    return m0 / length, m1 / length, m2 / length


@_jit
def medium_across(surf, to_front, p0, p1, p2, front_medium, back_medium, box_of, has_box,
                  box_min, box_max):
    """The medium past surface `surf` for a path that crossed it at p (`to_front`: towards
    the side its normal points to), as `PreparedScene.medium_across`: the surface's side
    medium, or past a medium box's face the medium whose box strictly holds the point (the
    last such, as there)."""
    side = front_medium[surf] if to_front else back_medium[surf]
    if box_of[surf] == VACUUM:
        return side
    inner = VACUUM
    for m in range(len(has_box)):
        if (has_box[m] and box_min[m, 0] < p0 < box_max[m, 0]
                and box_min[m, 1] < p1 < box_max[m, 1] and box_min[m, 2] < p2 < box_max[m, 2]):
            inner = m
    return side if inner == VACUUM else inner


@_jit
def step(lo, hi, step_index, key, pos, dirs, power, medium, bounce, path, initial_max,
         diff, coherent, t, tri, end, state, alive,
         sigma_t, sigma_s, grey, scatters, g, heterogeneous, bound_min, bound_max,
         majorant, voxels, grid_offsets, grid_shapes, grid_min, grid_max,
         triangle_surface, triangle_normal, triangles, vertex_normal, kind, albedo, ior,
         front_medium, back_medium, box_of, has_box, box_min, box_max,
         eps, store_beams, store_points, store_photons, adaptive, width_fixed, width_min,
         width_max, max_bounces, roulette_after, ledger, beam_row,
         beam_origin, beam_dir, beam_length, beam_power, beam_medium, beam_bounce, beam_path,
         beam_width, point_pos, point_dir, point_power, point_medium, point_bounce,
         ph_pos, ph_normal, ph_dir, ph_power, ph_surface, ph_bounce):
    """One wavefront step (`step_index`) of the paths in [lo, hi), after their casts (`t`,
    `tri`), path by path. Path p draws the numbers it needs from its stream of the step,
    `rng.path_stream(key, p, step_index)`: 0 the channel of the free flight, 1 its
    distance, 2-3 a new direction (HG or diffuse), 4 the Fresnel choice, 5 roulette, and
    delta tracking's from tracking.FIRST_TRACKING_NUMBER on. Path i books its power in
    `ledger[i // LEDGER_BLOCK]`. A path stores at most one beam, point and surface photon
    per step: the range's beams go to rows `beam_row + lo` on, its points and photons to
    rows `lo` on. Returns (beams, points, surface photons, paths that left their medium
    through a crack: state CRACKED, beams the firewall dropped as non-finite, and as empty,
    delta tracking's tentative collisions, and its paths with none of their grid ahead).

    1. The free flight: where the segment ends, and the free-flight distance: sampled in a
       homogeneous medium, delta-tracked in a grid medium (`tracking.track_path`).
    2. The medium: store the path's beam, then move it through its medium: pass-through
       weight, or collision weight and a new HG direction (with a photon point when asked).
       Sets `state` (ESCAPED, COLLIDED, CRACKED, AT_SURFACE) and books the absorbed and
       escaped power. A beam's widths are `width_fixed`, or with `adaptive` those of its
       path's differentials while they are `coherent` (a medium collision ends them),
       clamped to [width_min, width_max].
    3. The surface (state AT_SURFACE): scatter (state COLLIDED: any non-NULL surface) or
       cross it (CROSSED_NULL), and a crossing path takes the medium behind it
       (`medium_across`). A diffuse bounce is the adjoint of the shading-normal BSDF (Veach 1997
       §5.3, p. 155; docs/estimators.md "Shading normals"): directions are drawn ∝ cos
       about the shading normal n_s, and the weight is albedo · (|wi·n_s|/|wi·n_g|) ·
       (|wo·n_g|/|wo·n_s|), wi toward the light, wo the new direction. The first factor,
       which turns the flux that crossed the geometric surface into the flux the shading
       frame receives, is also in the stored photon's power. A path that arrives below the
       shading hemisphere, or would leave below the geometric surface, is absorbed (no
       light through the surface). With `adaptive`, the `coherent` paths' differentials
       are carried to the hit and through the surface (a diffuse bounce ends them).
    4. The bounce count, `max_bounces` and Russian roulette on the throughput relative to
       the emitted power (`alive`: the paths that go on).

    Each path's events are those the separate kernels of each stage gave before they were
    joined into one sweep, and each ledger row gets its terms in the same order."""
    nb = beam_row + lo
    np_ = lo
    nph = lo
    cracked = 0
    dropped_nonfinite = dropped_empty = 0
    tentative = outside = 0
    for i in range(lo, hi):
        block = i // LEDGER_BLOCK
        m = medium[i]
        stream = path_stream(key, path[i], step_index)
        # Where the segment ends (`end`: the surface hit, or the medium's bounds for a path
        # that left through a crack, `leaked`), and the free-flight distance `di` (inf
        # outside media).
        end[i] = t[i]
        di = np.inf
        leaked = False
        in_grid = False
        if m != VACUUM:
            # The medium's bounds, widened by eps.
            near, far = -np.inf, np.inf
            for k in range(3):
                near, far = slab_span(near, far, bound_min[m, k] - eps, bound_max[m, k] + eps,
                                      pos[i, k], dirs[i, k])
            bound = _box_exit(near, far)
            if bound < t[i]:
                leaked = True
                end[i] = bound
            if heterogeneous[m]:
                # The beam is short, ending at the delta-tracked collision: Tr_b / pdf = 1.
                in_grid = True
                di, drawn, missed = track_path(
                    stream, end[i], m, pos[i, 0], pos[i, 1], pos[i, 2], dirs[i, 0],
                    dirs[i, 1], dirs[i, 2], majorant, sigma_t, voxels, grid_offsets,
                    grid_shapes, grid_min, grid_max)
                tentative += drawn
                outside += missed
            else:
                channel = 0 if grey[m] else min(int(path_uniform(stream, 0) * 3), 2)
                s = sigma_t[m, channel]
                di = path_exponential(stream, 1) / s if s > 0 else np.inf
        if m == VACUUM:
            state[i] = ESCAPED if tri[i] == MISS else AT_SURFACE
            if state[i] == ESCAPED:
                for c in range(3):
                    _book(ledger, block, L_ESCAPED, c, power[i, c])
        else:
            length = min(di, end[i]) if in_grid else end[i]
            if scatters[m] and length > 0 and store_beams:
                verdict = beam_verdict(pos[i, 0], pos[i, 1], pos[i, 2], dirs[i, 0], dirs[i, 1],
                                       dirs[i, 2], length, power[i, 0], power[i, 1],
                                       power[i, 2])
                if verdict == BEAM_KEPT:
                    for c in range(3):
                        beam_origin[nb, c] = pos[i, c]
                        beam_dir[nb, c] = dirs[i, c]
                        beam_power[nb, c] = power[i, c]
                    beam_length[nb] = length
                    beam_medium[nb] = m
                    beam_bounce[nb] = bounce[i]
                    beam_path[nb] = path[i]
                    if adaptive and coherent[i]:
                        d0, d1, d2 = dirs[i, 0], dirs[i, 1], dirs[i, 2]
                        beam_width[nb, 0] = _width(diff, i, d0, d1, d2, 0.0, width_min,
                                                   width_max)
                        beam_width[nb, 1] = _width(diff, i, d0, d1, d2, length, width_min,
                                                   width_max)
                    else:
                        beam_width[nb, 0] = beam_width[nb, 1] = width_fixed
                    nb += 1
                elif verdict == BEAM_NONFINITE:
                    dropped_nonfinite += 1
                else:
                    dropped_empty += 1
            if di < end[i]:  # Medium collision: σs Tr / pdf, then a new direction by HG.
                for c in range(3):
                    old = power[i, c]
                    if grey[m]:
                        s_c = sigma_t[m, c]
                        w = sigma_s[m, c] / s_c if s_c > 0 else 0.0
                    else:
                        w = sigma_s[m, c] / _mean_relative_exp(sigma_t, m, di, True, c)
                        if not math.isfinite(w):
                            w = 0.0
                    power[i, c] = old * w
                    _book(ledger, block, L_MEDIUM, c, old - power[i, c])
                for c in range(3):
                    pos[i, c] = pos[i, c] + dirs[i, c] * di
                if store_points:
                    for c in range(3):
                        point_pos[np_, c] = pos[i, c]
                        point_dir[np_, c] = dirs[i, c]
                        point_power[np_, c] = power[i, c]
                    point_medium[np_] = m
                    point_bounce[np_] = bounce[i]
                    np_ += 1
                cos = _hg_cos(g[m], path_uniform(stream, 2))
                dirs[i, 0], dirs[i, 1], dirs[i, 2] = _around(dirs[i, 0], dirs[i, 1], dirs[i, 2],
                                                             cos, TWO_PI * path_uniform(stream, 3))
                if adaptive:
                    coherent[i] = False
                state[i] = COLLIDED
            else:  # Medium passage without collision: Tr / P(no collision) (1 in grey media).
                if not grey[m]:
                    for c in range(3):
                        old = power[i, c]
                        w = 1.0 / _mean_relative_exp(sigma_t, m, end[i], False, c)
                        if w == np.inf:
                            w = 0.0
                        power[i, c] = old * w
                        _book(ledger, block, L_MEDIUM, c, old - power[i, c])
                if leaked:
                    state[i] = CRACKED
                elif tri[i] == MISS:
                    state[i] = ESCAPED
                    for c in range(3):
                        _book(ledger, block, L_ESCAPED, c, power[i, c])
                else:
                    state[i] = AT_SURFACE
        if state[i] == CRACKED:
            cracked += 1
        elif state[i] == AT_SURFACE:
            k = tri[i]
            surf = triangle_surface[k]
            n0, n1, n2 = triangle_normal[k, 0], triangle_normal[k, 1], triangle_normal[k, 2]
            w0, w1, w2 = dirs[i, 0], dirs[i, 1], dirs[i, 2]
            ti = t[i]
            h0, h1, h2 = pos[i, 0] + w0 * ti, pos[i, 1] + w1 * ti, pos[i, 2] + w2 * ti
            cos_n = n0 * w0 + n1 * w1 + n2 * w2
            sign = 1.0 if cos_n < 0 else -1.0
            f0, f1, f2 = n0 * sign, n1 * sign, n2 * sign  # facing the side the photon came from
            kd = kind[surf]
            cross = False
            keep_diff = adaptive and coherent[i]
            if keep_diff:
                _transfer(diff, i, ti, w0, w1, w2, n0, n1, n2)
            if kd == NULL:
                cross = True
            elif kd == DIFFUSE:
                s0, s1, s2 = _shading_normal(_corners(triangles, vertex_normal, k), h0, h1,
                                             h2, n0, n1, n2)
                s0, s1, s2 = s0 * sign, s1 * sign, s2 * sign  # on the arrival side, as f
                # A flat triangle's shading normal is its geometric one, bit for bit, and both
                # ratios are 1: skipping them keeps flat surfaces' paths what they always were.
                flat = s0 == f0 and s1 == f1 and s2 == f2
                cos_in_g = -(w0 * f0 + w1 * f1 + w2 * f2)
                cos_in_s = -(w0 * s0 + w1 * s1 + w2 * s2)
                arrive = 1.0 if flat else (cos_in_s / cos_in_g if cos_in_s > 0 else 0.0)
                if store_photons and bounce[i] >= 1 and arrive > 0:
                    ph_pos[nph, 0], ph_pos[nph, 1], ph_pos[nph, 2] = h0, h1, h2
                    ph_normal[nph, 0], ph_normal[nph, 1], ph_normal[nph, 2] = f0, f1, f2
                    ph_dir[nph, 0], ph_dir[nph, 1], ph_dir[nph, 2] = w0, w1, w2
                    for c in range(3):
                        ph_power[nph, c] = power[i, c] * arrive
                    ph_surface[nph] = surf
                    ph_bounce[nph] = bounce[i]
                    nph += 1
                cos_out_s = math.sqrt(path_uniform(stream, 2))
                o0, o1, o2 = _around(s0, s1, s2, cos_out_s, TWO_PI * path_uniform(stream, 3))
                dirs[i, 0], dirs[i, 1], dirs[i, 2] = o0, o1, o2
                cos_out_g = o0 * f0 + o1 * f1 + o2 * f2
                leave = 1.0
                if not flat:
                    leave = cos_out_g / cos_out_s if cos_out_g > 0 and cos_out_s > 0 else 0.0
                for c in range(3):
                    old = power[i, c]
                    if flat:
                        power[i, c] = old * albedo[surf, c]
                        _book(ledger, block, L_SURFACE, c, old * (1.0 - albedo[surf, c]))
                    else:
                        power[i, c] = old * albedo[surf, c] * (arrive * leave)
                        _book(ledger, block, L_SURFACE, c, old - power[i, c])
                if adaptive:
                    coherent[i] = False
            elif kd == MIRROR:
                k2 = 2.0 * (w0 * f0 + w1 * f1 + w2 * f2)
                dirs[i, 0], dirs[i, 1], dirs[i, 2] = w0 - k2 * f0, w1 - k2 * f1, w2 - k2 * f2
                if keep_diff:
                    _reflect_differentials(diff, i, f0, f1, f2)
            elif kd == DIELECTRIC:  # reflect with probability F, else refract
                entering = cos_n < 0
                e0, e1, e2 = (n0, n1, n2) if entering else (-n0, -n1, -n2)
                eta = 1.0 / ior[surf] if entering else ior[surf]
                cos_i = -(w0 * e0 + w1 * e1 + w2 * e2)
                sin2_t = eta * eta * max(0.0, 1.0 - cos_i * cos_i)
                cos_t = math.sqrt(max(0.0, 1.0 - sin2_t))
                if sin2_t >= 1.0:
                    f = 1.0
                else:
                    rs = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
                    rp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
                    f = 0.5 * (rs * rs + rp * rp)
                    if math.isnan(f):
                        f = 1.0
                if path_uniform(stream, 4) >= f:
                    cross = True
                    k2 = eta * cos_i - cos_t
                    x0, x1, x2 = eta * w0 + k2 * e0, eta * w1 + k2 * e1, eta * w2 + k2 * e2
                    norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
                    dirs[i, 0], dirs[i, 1], dirs[i, 2] = x0 / norm, x1 / norm, x2 / norm
                    if keep_diff:
                        if cos_t > 0.0:
                            _refract_differentials(diff, i, eta, cos_i, cos_t, e0, e1, e2)
                        else:  # at the critical angle the refracted spread is unbounded
                            coherent[i] = False
                else:
                    k2 = 2.0 * (w0 * e0 + w1 * e1 + w2 * e2)
                    dirs[i, 0], dirs[i, 1], dirs[i, 2] = w0 - k2 * e0, w1 - k2 * e1, w2 - k2 * e2
                    if keep_diff:
                        _reflect_differentials(diff, i, e0, e1, e2)
            # Crossing puts the path on the far side of the surface.
            side = -eps if cross else eps
            pos[i, 0], pos[i, 1], pos[i, 2] = h0 + f0 * side, h1 + f1 * side, h2 + f2 * side
            state[i] = CROSSED_NULL if kd == NULL else COLLIDED
            if cross:  # into the medium on the surface's far side
                medium[i] = medium_across(surf, cos_n > 0, pos[i, 0], pos[i, 1], pos[i, 2],
                                          front_medium, back_medium, box_of, has_box,
                                          box_min, box_max)
        # Count the scattering event (state COLLIDED), stop paths past `max_bounces`, play
        # Russian roulette on the throughput relative to the emitted power.
        live = state[i] != ESCAPED
        if state[i] == COLLIDED:
            bounce[i] += 1
            if bounce[i] > max_bounces:
                for c in range(3):
                    _book(ledger, block, L_TRUNCATED, c, power[i, c])
                live = False
            elif bounce[i] >= roulette_after:
                pmax = max(power[i, 0], max(power[i, 1], power[i, 2]))
                q = pmax / initial_max[i]
                q = 0.0 if math.isnan(q) else min(max(q, 0.0), 1.0)
                if path_uniform(stream, 5) >= q:
                    for c in range(3):
                        _book(ledger, block, L_ROULETTE, c, power[i, c])
                    live = False
                elif q < 1.0:
                    for c in range(3):
                        old = power[i, c]
                        power[i, c] = old / q
                        _book(ledger, block, L_ROULETTE, c, -(power[i, c] - old))
        alive[i] = live and (power[i, 0] > 0 or power[i, 1] > 0 or power[i, 2] > 0)
    return (nb - beam_row - lo, np_ - lo, nph - lo, cracked, dropped_nonfinite, dropped_empty,
            tentative, outside)


@_jit
def compact(alive, pos, dirs, power, medium, bounce, path, initial_max, diff, coherent):
    """Move the rows of the paths that go on (`alive`) to the front, in order, in place;
    returns how many there are (the wavefront's new length). `diff` and `coherent` have no
    rows without adaptive beam widths."""
    carry_diff = len(coherent) > 0
    j = 0
    for i in range(len(alive)):
        if not alive[i]:
            continue
        if j != i:
            for c in range(3):
                pos[j, c] = pos[i, c]
                dirs[j, c] = dirs[i, c]
                power[j, c] = power[i, c]
            medium[j] = medium[i]
            bounce[j] = bounce[i]
            path[j] = path[i]
            initial_max[j] = initial_max[i]
            if carry_diff:
                for c in range(diff.shape[1]):
                    diff[j, c] = diff[i, c]
                coherent[j] = coherent[i]
        j += 1
    return j
