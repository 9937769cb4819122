"""Bounded interference: the association of :mod:`uavbs_des.models.downlink` at swarm sizes,
exact near every device and interpolated beyond a radius, with a proven bound on the error.

Key ``channel.interference``: ``"exact"`` sums every UAV's power at every device (M x N pairs
per association); ``"bounded"`` does what follows; ``"auto"`` (the default) is exact below
:data:`AUTO_PAIRS` device-UAV pairs per association -- the paper's size, so its results are
the exact ones -- and bounded from there.

**What stays exact.** With identical radios and a path loss that falls with distance, a
device's strongest signal, hence its best SINR (S / (T - S + noise) grows with S), comes from
its nearest UAV in slant distance. The bounded association finds it exactly (the same
received powers, bit for bit, the same first of equal maxima), and it decides exactly whether
the device reaches gamma_th: where the bound below cannot tell, that device's sum is taken over
every UAV. So who can be served is the exact association's; only the per-UAV cap's ranking of
an over-full UAV's devices uses the bounded SINRs, and may swap two whose SINRs differ by less
than the bound.

**The approximation.** Devices are grouped in square blocks of ``b x b`` cells of side ``c``.
For each block, the UAVs closer than ``R`` (horizontally, to the block) or that can be the
nearest UAV of some point of the block are *near*: their powers are summed exactly for each
device. The *far* UAVs' total power I_far is computed exactly at the corners of the block's
cells and bilinearly interpolated inside each cell.

**The bound.** For one far UAV, f(x) = g u^-k (u = |x - y|^2 + h^2, alpha = 2k) has
|f_xx|, |f_yy| <= 2k (2k + 1) f / u, and bilinear interpolation on a c x c cell errs by at most
(c^2 / 8)(max |f_xx| + max |f_yy|). Every far UAV is at least R from every point of the cell,
so u >= R^2, and across the cell u varies by a factor of at most (1 + sqrt(2) c / R)^2. Hence,
with q = c / R, each far term -- and so their sum, interpolation being linear -- errs
relatively by at most

    eps = (q^2 / 2) k (2k + 1) (1 + sqrt(2) q)^(2k)          (1.5 q^2 (1 + sqrt(2) q)^2 at alpha = 2)

The interference I = I_near + I_far (the serving UAV excluded) then errs by at most eps I, and
the SINR S / (I + noise) by a relative at most eps / (1 - eps). :func:`plan` picks q so that
eps = :data:`EPS` (1 %), and R and b to make the least work; the plan falls back to the exact
sum when it would not save at least half of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavbs_des.models import kernels
from uavbs_des.models.free_space import power_from_d2

#: Relative error bound on each far UAV's interpolated power, hence on the interference.
EPS = 0.01
#: ``"auto"``: the bounded sum from this many device-UAV pairs per association (2^22: 4.2 M;
#: 50 UAVs x 10,000 devices is 0.5 M, the paper's 4 x 400 is 1,600).
AUTO_PAIRS = 1 << 22
#: Interference modes of the ``channel.interference`` key.
MODES = ("auto", "exact", "bounded")


def error_bound(q: float, alpha: float) -> float:
    """eps: the relative error bound of one far UAV's interpolated power, for cell / radius q."""
    k = alpha / 2.0
    return 0.5 * q * q * k * (2.0 * k + 1.0) * (1.0 + math.sqrt(2.0) * q) ** (2.0 * k)


def sinr_error_bound(alpha: float = 2.0, eps: float = EPS) -> float:
    """The bound on the relative error of a bounded SINR: eps / (1 - eps)."""
    return eps / (1.0 - eps)


def cell_ratio(alpha: float, eps: float = EPS) -> float:
    """The largest q = c / R whose :func:`error_bound` is at most ``eps`` (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if error_bound(mid, alpha) <= eps else (lo, mid)
    return lo


@dataclass(frozen=True)
class Plan:
    """Blocks of the bounded sum: origin (x0, y0) (m), cell side (m), b cells a block side,
    nbx x nby blocks, radius R (m), the bound eps, and the estimated pairs against M N."""

    x0: float
    y0: float
    cell_m: float
    b: int
    nbx: int
    nby: int
    radius_m: float
    eps: float
    work: float
    exact_work: float


def plan(ground_xy: np.ndarray, uav_xyz: np.ndarray, alpha: float, eps: float = EPS) -> Plan | None:
    """The cheapest blocks for these devices and UAVs, or None if exact is as cheap (within 2x).

    Cost model, in pair evaluations: per block, N to sort the UAVs near/far and (b + 1)^2 far
    UAVs at the corners; per device, the near UAVs, from the UAVs' mean density over the
    bounding box of devices and UAVs.
    """
    m, n = len(ground_xy), len(uav_xyz)
    if m == 0 or n < 2:
        return None
    x0, y0 = float(ground_xy[:, 0].min()), float(ground_xy[:, 1].min())
    w = max(float(ground_xy[:, 0].max()) - x0, 1.0)
    h = max(float(ground_xy[:, 1].max()) - y0, 1.0)
    span = max(w, h, float(np.ptp(uav_xyz[:, 0])), float(np.ptp(uav_xyz[:, 1])), 1.0)
    density = n / (span * span)  # UAVs per m^2, at least over the devices' box
    q = cell_ratio(alpha, eps)
    best: tuple[float, float, int] | None = None
    for radius in np.geomspace(span / 256, span, 33):
        cell = q * radius
        for b in (1, 2, 4, 8, 16, 32):
            side = b * cell
            blocks = math.ceil(w / side) * math.ceil(h / side)
            if blocks > 4 * m + 16:
                continue
            near = min(n, density * (side + 2 * radius) ** 2 + 1)
            work = blocks * (n + (b + 1) ** 2 * (n - near)) + m * near
            if best is None or work < best[0]:
                best = (work, radius, b)
    if best is None or best[0] > 0.5 * m * n:
        return None
    work, radius, b = best
    cell = q * radius
    side = b * cell
    nbx, nby = max(1, math.ceil(w / side)), max(1, math.ceil(h / side))
    return Plan(x0, y0, cell, b, nbx, nby, float(radius), eps, float(work), float(m * n))


def best_sinr_bounded(ground_xy: np.ndarray, uav_xyz: np.ndarray, radio, p: Plan) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`uavbs_des.models.downlink.best_sinr` with the bounded interference of plan ``p``.

    Two implementations give the same bits: the compiled kernel (the ``fast`` extra), which
    runs for alpha = 2, and numpy (:func:`bounded_best_sinr_numpy`), which runs without numba
    and for any other alpha (numba's and numpy's powers may differ in the last bit, and numpy
    was the faster there: docs/PERFORMANCE.md).

    Returns:
        (the nearest UAV of every point, its SINR within the bound, how many points were
        summed exactly).
    """
    m = len(ground_xy)
    best = np.empty(m, dtype=np.int64)
    best_g = np.empty(m)
    gx, gy = np.ascontiguousarray(ground_xy[:, 0]), np.ascontiguousarray(ground_xy[:, 1])
    ux, uy = np.ascontiguousarray(uav_xyz[:, 0]), np.ascontiguousarray(uav_xyz[:, 1])
    h2 = np.ascontiguousarray(uav_xyz[:, 2] ** 2)
    half = radio.path_loss_exponent / 2.0
    kernel = kernels.bounded_kernel() if half == 1.0 else None
    if kernel is None:
        exact = bounded_best_sinr_numpy(gx, gy, ux, uy, h2, radio.gain_w, half, radio.noise_w, radio.threshold, p,
                                        best, best_g)  # fmt: skip
        return best, best_g, exact
    exact = kernel(
        gx, gy, ux, uy, h2, radio.gain_w, radio.noise_w, radio.threshold,
        p.eps, p.x0, p.y0, p.cell_m, p.b, p.nbx, p.nby, p.radius_m, best, best_g,
    )  # fmt: skip
    return best, best_g, int(exact)


def _power_by_uav(
    ux: np.ndarray, uy: np.ndarray, h2: np.ndarray, x: np.ndarray, y: np.ndarray, gain: float, half: float
) -> np.ndarray:
    """The power (W) of the UAVs (ux, uy, h2) at the points (x, y), shape (UAVs, points), C
    order: (dx^2 + dy^2) + h^2 then the path loss, as the kernel ((u - x)^2 is (x - u)^2
    exactly), in two buffers."""
    d2 = np.subtract.outer(ux, x)
    d2 *= d2
    dy = np.subtract.outer(uy, y)
    dy *= dy
    d2 += dy
    d2 += h2[:, None]
    return power_from_d2(gain, half, d2)


def _sequential_sum(terms: np.ndarray) -> np.ndarray:
    """The sum over axis 0 of ``terms`` (K, M), added row after row in index order, as the
    compiled kernel's ``total += r``: numpy's reduction over the first axis of a C-contiguous
    array accumulates row by row (tests/models/test_bounded.py pins the bits) -- except for a
    single column, which it sums pairwise as a 1-D array: that one gets a second, ignored."""
    if terms.shape[1] == 1:
        terms = np.concatenate([terms, terms], axis=1)
        return np.add.reduce(terms, axis=0)[:1]
    return np.add.reduce(terms, axis=0)


def bounded_best_sinr_numpy(
    gx: np.ndarray, gy: np.ndarray, ux: np.ndarray, uy: np.ndarray, h2: np.ndarray, gain: float, half: float,
    noise: float, threshold: float, p: Plan, best: np.ndarray, best_g: np.ndarray,
) -> int:  # fmt: skip
    """The compiled kernel (:func:`uavbs_des.models._numba_bounded.bounded_best_sinr`) in numpy,
    one block of devices at a time on (UAVs, devices) arrays: the same near and far sets, the
    same additions in the same order, so the same bits. Returns how many devices were summed
    exactly."""
    m = len(gx)
    side = p.cell_m * p.b
    bx = np.minimum(np.maximum(((gx - p.x0) / side).astype(np.int64), 0), p.nbx - 1)
    by = np.minimum(np.maximum(((gy - p.y0) / side).astype(np.int64), 0), p.nby - 1)
    blk = by * p.nbx + bx
    # The devices of each block, in index order: a stable sort (numpy's radix sort for keys
    # of 16 bits, 10x faster than its merge sort on a million devices).
    order = np.argsort(blk.astype(np.int16) if p.nbx * p.nby < 1 << 15 else blk, kind="stable")
    starts = np.searchsorted(blk[order], np.arange(p.nbx * p.nby + 1))
    sx, sy = gx[order], gy[order]  # by block: each block's devices are a slice
    s_best, s_g = np.empty(m, dtype=np.int64), np.empty(m)
    r2 = p.radius_m * p.radius_m
    b, cell = p.b, p.cell_m
    steps = np.arange(b + 1) * cell
    exact = 0
    for k in np.flatnonzero(np.diff(starts)).tolist():
        lo, hi = starts[k], starts[k + 1]
        bx0 = p.x0 + (k % p.nbx) * side
        by0 = p.y0 + (k // p.nbx) * side
        bx1, by1 = bx0 + side, by0 + side
        fx = np.maximum(np.abs(ux - bx0), np.abs(ux - bx1))
        fy = np.maximum(np.abs(uy - by0), np.abs(uy - by1))
        top_u = float((fx * fx + fy * fy + h2).min()) * (1.0 + 1e-9)
        dx = np.maximum(np.maximum(bx0 - ux, 0.0), ux - bx1)
        dy = np.maximum(np.maximum(by0 - uy, 0.0), uy - by1)
        d2 = dx * dx + dy * dy
        is_near = (d2 < r2) | (d2 + h2 <= top_u)
        near, far = np.flatnonzero(is_near), np.flatnonzero(~is_near)
        # The far UAVs' interference at the (b + 1) x (b + 1) corners, corner (a, c) at a * (b + 1) + c.
        if len(far):
            cx = np.repeat(bx0 + steps, b + 1)
            cy = np.tile(by0 + steps, b + 1)
            corners = _sequential_sum(_power_by_uav(ux[far], uy[far], h2[far], cx, cy, gain, half))
        else:
            corners = np.zeros((b + 1) * (b + 1))
        x, y = sx[lo:hi], sy[lo:hi]
        tx = (x - bx0) / cell
        ty = (y - by0) / cell
        ca = np.minimum(np.maximum(tx.astype(np.int64), 0), b - 1)  # int() truncates, as astype
        cb = np.minimum(np.maximum(ty.astype(np.int64), 0), b - 1)
        tx = np.minimum(np.maximum(tx - ca, 0.0), 1.0)
        ty = np.minimum(np.maximum(ty - cb, 0.0), 1.0)
        c00, c01 = corners[ca * (b + 1) + cb], corners[ca * (b + 1) + cb + 1]
        c10, c11 = corners[(ca + 1) * (b + 1) + cb], corners[(ca + 1) * (b + 1) + cb + 1]
        i_far = (1.0 - tx) * ((1.0 - ty) * c00 + ty * c01) + tx * ((1.0 - ty) * c10 + ty * c11)
        rx = _power_by_uav(ux[near], uy[near], h2[near], x, y, gain, half)  # (near, devices)
        kk = rx.argmax(axis=0)  # the first of equal maxima, as the kernel's strict r > top
        top = rx[kk, np.arange(hi - lo)]
        total = _sequential_sum(rx)
        rest = total - top
        s_best[lo:hi] = near[kk]
        g_lo = top / (rest + i_far / (1.0 - p.eps) + noise)
        g_hi = top / (rest + i_far / (1.0 + p.eps) + noise)
        g = top / (rest + i_far + noise)
        if len(far):
            unsure = np.flatnonzero((g_lo < threshold) & (threshold <= g_hi))
            if len(unsure):  # the bound cannot tell: the exact sum over every UAV
                all_total = _sequential_sum(_power_by_uav(ux, uy, h2, x[unsure], y[unsure], gain, half))
                g[unsure] = top[unsure] / (all_total - top[unsure] + noise)
                exact += len(unsure)
        s_g[lo:hi] = g
    best[order] = s_best
    best_g[order] = s_g
    return exact
