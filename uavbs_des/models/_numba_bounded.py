"""numba kernel of the bounded interference (:mod:`uavbs_des.models.bounded`, the ``fast`` extra);
imported only through :func:`uavbs_des.models.kernels.bounded_kernel`."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def bounded_best_sinr(  # noqa: PLR0913, PLR0915 (one flat kernel: numba compiles it whole)
    gx, gy, ux, uy, h2, gain, noise, threshold, eps, x0, y0, cell, b, nbx, nby, radius, best, best_g
):
    """:func:`uavbs_des.models.bounded.best_sinr_bounded` on the plan's blocks for alpha = 2 (the
    power gain / d^2); returns how many devices were computed exactly because their threshold
    test was within the bound. :func:`uavbs_des.models.bounded.bounded_best_sinr_numpy` makes
    the same operations in the same order."""
    m, n = len(gx), len(ux)
    side = cell * b
    nblocks = nbx * nby
    # Devices by block (a counting sort).
    blk = np.empty(m, np.int64)
    count = np.zeros(nblocks + 1, np.int64)
    for i in range(m):
        bx = min(max(int((gx[i] - x0) / side), 0), nbx - 1)
        by = min(max(int((gy[i] - y0) / side), 0), nby - 1)
        blk[i] = by * nbx + bx
        count[blk[i] + 1] += 1
    for k in range(nblocks):
        count[k + 1] += count[k]
    order = np.empty(m, np.int64)
    fill = count[:-1].copy()
    for i in range(m):
        order[fill[blk[i]]] = i
        fill[blk[i]] += 1
    near = np.empty(n, np.int64)
    far = np.empty(n, np.int64)
    corners = np.empty((b + 1, b + 1))
    r2 = radius * radius
    exact = 0
    for k in range(nblocks):
        lo, hi = count[k], count[k + 1]
        if lo == hi:
            continue
        bx0 = x0 + (k % nbx) * side
        by0 = y0 + (k // nbx) * side
        bx1, by1 = bx0 + side, by0 + side
        # U: no point of the block has its nearest UAV (slant) beyond sqrt(U).
        top_u = np.inf
        for j in range(n):
            fx = max(abs(ux[j] - bx0), abs(ux[j] - bx1))
            fy = max(abs(uy[j] - by0), abs(uy[j] - by1))
            top_u = min(top_u, fx * fx + fy * fy + h2[j])
        top_u *= 1.0 + 1e-9  # rounding: a UAV too many in the near set is only exact work
        n_near = n_far = 0
        for j in range(n):
            dx = max(bx0 - ux[j], 0.0, ux[j] - bx1)
            dy = max(by0 - uy[j], 0.0, uy[j] - by1)
            d2 = dx * dx + dy * dy
            if d2 < r2 or d2 + h2[j] <= top_u:
                near[n_near] = j
                n_near += 1
            else:
                far[n_far] = j
                n_far += 1
        # The far UAVs' interference at the corners of the block's cells.
        for a in range(b + 1):
            cx = bx0 + a * cell
            for c in range(b + 1):
                cy = by0 + c * cell
                s = 0.0
                for q in range(n_far):
                    j = far[q]
                    dx = cx - ux[j]
                    dy = cy - uy[j]
                    s += gain / (dx * dx + dy * dy + h2[j])
                corners[a, c] = s
        for p in range(lo, hi):
            i = order[p]
            x, y = gx[i], gy[i]
            tx = (x - bx0) / cell
            ty = (y - by0) / cell
            ca = min(max(int(tx), 0), b - 1)
            cb = min(max(int(ty), 0), b - 1)
            tx = min(max(tx - ca, 0.0), 1.0)
            ty = min(max(ty - cb, 0.0), 1.0)
            i_far = (1.0 - tx) * ((1.0 - ty) * corners[ca, cb] + ty * corners[ca, cb + 1]) + tx * (
                (1.0 - ty) * corners[ca + 1, cb] + ty * corners[ca + 1, cb + 1]
            )
            top = -1.0
            kk = 0
            total = 0.0
            for q in range(n_near):  # in index order: the first of equal maxima, as argmax
                j = near[q]
                dx = x - ux[j]
                dy = y - uy[j]
                r = gain / (dx * dx + dy * dy + h2[j])
                total += r
                if r > top:
                    top = r
                    kk = j
            rest = total - top
            best[i] = kk
            g_lo = top / (rest + i_far / (1.0 - eps) + noise)
            g_hi = top / (rest + i_far / (1.0 + eps) + noise)
            if n_far and g_lo < threshold <= g_hi:  # the bound cannot tell: the exact sum
                total = 0.0
                for j in range(n):
                    dx = x - ux[j]
                    dy = y - uy[j]
                    total += gain / (dx * dx + dy * dy + h2[j])
                best_g[i] = top / (total - top + noise)
                exact += 1
            else:
                best_g[i] = top / (rest + i_far + noise)
    return exact
