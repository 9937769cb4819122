"""Downlink SINR, device association and ground coverage (paper Eqs. 1-2).

    gamma_ij = eta P d_ij^-alpha / (sum_{z != j} eta P d_iz^-alpha + sigma^2),
    d_ij = sqrt(dx^2 + dy^2 + h_j^2)                       (LOS is guaranteed)

A device is served by the UAV of strongest SINR if that SINR is >= gamma_th; a UAV serves at
most ``cap`` devices and, when more want it, keeps those of strongest SINR (the rest are not
served). Ties in SINR go to the lower UAV index, so a device equidistant from two UAVs is
served (the authors' code served it by neither).

Beyond the paper (``channel.*`` keys, docs/MODEL.md):

* ``model = "al_hourani"``: the received power is P 10^(-PL / 10) with the air-to-ground path
  loss PL of :mod:`uavbs_des.models.air_to_ground` (free space at the carrier frequency plus an
  excess loss that falls with the elevation angle), instead of eta P d^-alpha;
* ``channels = K`` > 1: each UAV transmits on one of K channels (``uav_channel``), and only
  the UAVs on a UAV's channel interfere with it; ``noise_w`` is the noise in one channel's
  band (the scenario's noise over the whole band, divided by K);
* ``uav_power_w``: each UAV's own transmit power P_j instead of one P for all.

With one channel the strongest signal still gives the strongest SINR (every UAV's SINR at a
point shares the same total), whatever the path loss and the powers; with K channels the
association takes the largest SINR itself, each over its own channel's total.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass

import numpy as np

from uavbs_des.models import air_to_ground, bounded, kernels
from uavbs_des.models.free_space import power_from_d2

UNSERVED = -1


@dataclass(frozen=True)
class RadioParams:
    """Radio parameters of every UAV-BS.

    Attributes:
        tx_power_w: P, transmit power (W).
        attenuation_db: eta, attenuation at 1 m (dB, <= 0 typically).
        path_loss_exponent: alpha (dimensionless).
        noise_w: sigma^2, noise power at the receiver (W).
        sinr_threshold_db: gamma_th (dB).
        max_devices: Most devices one UAV serves at once.
        interference: How the interference is summed: ``"exact"`` (every UAV), ``"bounded"``
            (exact near each point, interpolated beyond a radius, :mod:`uavbs_des.models.bounded`)
            or ``"auto"`` (bounded from :data:`uavbs_des.models.bounded.AUTO_PAIRS` pairs).
            The bounded sum needs the paper's radio (:attr:`plain`): ``"auto"`` sums exactly
            otherwise, ``"bounded"`` is refused.
        model: ``"free_space"`` (eta P d^-alpha, the paper's) or ``"al_hourani"``
            (:mod:`uavbs_des.models.air_to_ground`; ``attenuation_db`` and
            ``path_loss_exponent`` then play no part).
        carrier_hz: ``al_hourani``: carrier frequency of the free-space part (Hz).
        environment: ``al_hourani``: the built-up environment's parameters.
        los: ``al_hourani``: ``"mean"`` path loss, or ``"bernoulli"``: LoS or NLoS per link,
            from the uniforms the caller passes (``los_u``; without them, the mean).
        channels: K, the number of channels.
        uav_channel: The channel of each UAV row of the positions passed (None: all on 0).
        uav_power_w: The transmit power of each UAV row (W; None: ``tx_power_w`` for all).
    """

    tx_power_w: float
    attenuation_db: float
    path_loss_exponent: float
    noise_w: float
    sinr_threshold_db: float
    max_devices: int
    interference: str = "exact"
    model: str = "free_space"
    carrier_hz: float = 2e9
    environment: air_to_ground.Environment | None = None
    los: str = "mean"
    channels: int = 1
    uav_channel: tuple[int, ...] | None = None
    uav_power_w: tuple[float, ...] | None = None

    @property
    def plain(self) -> bool:
        """The paper's radio: free space, one channel, one transmit power. Only it runs the
        compiled kernel and the bounded sum (both assume it)."""
        return self.model == "free_space" and self.uav_channel is None and self.uav_power_w is None

    def of_uavs(self, rows) -> RadioParams:
        """This radio for the UAVs ``rows`` (indices into :attr:`uav_channel` and
        :attr:`uav_power_w`): what a caller passes with the positions of a subset of UAVs
        (the live ones). The same object when nothing is per UAV."""
        if self.uav_channel is None and self.uav_power_w is None:
            return self
        rows = np.asarray(rows, dtype=np.int64)
        ch = None if self.uav_channel is None else tuple(np.asarray(self.uav_channel)[rows].tolist())
        pw = None if self.uav_power_w is None else tuple(np.asarray(self.uav_power_w)[rows].tolist())
        return dataclasses.replace(self, uav_channel=ch, uav_power_w=pw)

    def check_uavs(self, n: int) -> None:
        """Raise ValueError unless the per-UAV attributes cover exactly ``n`` UAVs."""
        for name in ("uav_channel", "uav_power_w"):
            v = getattr(self, name)
            if v is not None and len(v) != n:
                raise ValueError(f"radio.{name} has {len(v)} UAVs, the positions {n}: pass radio.of_uavs(rows)")

    @property
    def gain_w(self) -> float:
        """eta * P (W at 1 m)."""
        return 10.0 ** (self.attenuation_db / 10.0) * self.tx_power_w

    @property
    def threshold(self) -> float:
        """gamma_th as a linear ratio."""
        return 10.0 ** (self.sinr_threshold_db / 10.0)


def received_power(
    ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, los_u: np.ndarray | None = None
) -> np.ndarray:
    """Received power (W) at each ground point from each UAV, shape (M, N).

    ``los_u``: with ``radio.los = "bernoulli"``, one uniform in [0, 1) per point and UAV, shape
    (M, N): the link is in LoS when its uniform is below P_LoS (else the mean path loss).
    """
    radio.check_uavs(len(uav_xyz))
    return _received_power_into(ground_xy[:, 0], ground_xy[:, 1], uav_xyz, radio, los_u=los_u)


def _received_power_into(
    gx: np.ndarray,
    gy: np.ndarray,
    uav_xyz: np.ndarray,
    radio: RadioParams,
    by_uav: bool = False,
    los_u: np.ndarray | None = None,
    scratch: _Scratch | None = None,
) -> np.ndarray:
    """:func:`received_power` of the points (gx, gy), in place in one (M, N) buffer, or (N, M)
    with ``by_uav`` (the paper's radio only). With ``scratch`` the buffers are its arrays
    (the result is one of them: the caller reads it before the next call).

    The same operations in the same order as ``gain / (dx^2 + dy^2 + h^2)``, so the same bits
    in either layout ((u - g)^2 is (g - u)^2 exactly).
    """
    ux, uy, h2 = uav_xyz[:, 0], uav_xyz[:, 1], uav_xyz[:, 2] ** 2
    shape = (len(ux), len(gx)) if by_uav else (len(gx), len(ux))
    d2 = dy = None
    if scratch is not None:
        d2, dy = scratch.array("d2", shape), scratch.array("dy", shape)
    if by_uav:
        d2 = np.subtract.outer(ux, gx, out=d2)
        dy = np.subtract.outer(uy, gy, out=dy)
    else:
        d2 = np.subtract.outer(gx, ux, out=d2)
        dy = np.subtract.outer(gy, uy, out=dy)
    np.multiply(d2, d2, out=d2)
    np.multiply(dy, dy, out=dy)
    d2 += dy
    if radio.model == "al_hourani":
        return _air_to_ground_into(d2, uav_xyz[:, 2], radio, los_u)
    d2 += h2[:, None] if by_uav else h2
    gain = radio.gain_w if radio.uav_power_w is None else _gains(radio)
    return power_from_d2(gain, radio.path_loss_exponent / 2.0, d2)


def _gains(radio: RadioParams) -> np.ndarray:
    """eta P_j of every UAV row (W at 1 m), shape (N,)."""
    return 10.0 ** (radio.attenuation_db / 10.0) * np.asarray(radio.uav_power_w, dtype=float)


def _air_to_ground_into(r2: np.ndarray, h: np.ndarray, radio: RadioParams, los_u: np.ndarray | None) -> np.ndarray:
    """P_j 10^(-PL / 10) (W) from the squared horizontal distances ``r2`` (M, N) and the UAVs'
    altitudes ``h`` (N,), in place in ``r2``: PL is FSPL at ``radio.carrier_hz`` plus the excess
    loss of :func:`uavbs_des.models.air_to_ground.excess_loss_db` (the mean, or the LoS draws
    ``los_u`` with ``radio.los = "bernoulli"``)."""
    env = radio.environment
    if env is None:
        raise ValueError('radio.model "al_hourani" needs radio.environment')
    theta = np.degrees(np.arctan2(h, np.sqrt(r2)))
    u = los_u if radio.los == "bernoulli" else None
    excess = air_to_ground.excess_loss_db(theta, env, u)
    r2 += h * h  # the slant distance squared
    power = radio.tx_power_w if radio.uav_power_w is None else np.asarray(radio.uav_power_w, dtype=float)
    np.divide(power * air_to_ground.gain_at_1m(radio.carrier_hz), r2, out=r2)
    excess *= -0.1
    r2 *= np.power(10.0, excess, out=excess)
    return r2


def sinr(ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams) -> np.ndarray:
    """Linear SINR of every ground point from every UAV, shape (M, N).

    Every UAV in ``uav_xyz`` interferes with every other on its channel (chi_int = all other
    live UAVs on it; with one channel, all of them).
    """
    rx = received_power(ground_xy, uav_xyz, radio)
    if radio.uav_channel is None:
        total = rx.sum(axis=1, keepdims=True)
        return rx / (total - rx + radio.noise_w)
    return rx / (_channel_totals(rx, radio) - rx + radio.noise_w)


def _channel_totals(rx: np.ndarray, radio: RadioParams) -> np.ndarray:
    """The total power of each point on each UAV's channel, shape (M, N): sum over z on
    channel(j) of rx[:, z], in numpy's own summation (not a matrix product, whose order of
    additions is the BLAS library's and its threads')."""
    ch = np.asarray(radio.uav_channel, dtype=np.int64)
    totals = np.zeros((len(rx), radio.channels))
    for k in np.unique(ch).tolist():
        totals[:, k] = np.add.reduce(rx[:, ch == k], axis=1)
    return totals[:, ch]


def associate(
    ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, los_u: np.ndarray | None = None
) -> np.ndarray:
    """Serving UAV of every device, or ``UNSERVED`` (-1).

    Args:
        ground_xy: Device positions (m), shape (M, 2).
        uav_xyz: Positions of the live UAVs (m), shape (N, 3); N may be 0.
        radio: Radio parameters, including the threshold and the per-UAV cap.
        los_u: ``radio.los = "bernoulli"``: the links' uniforms, shape (M, N) (:func:`received_power`).

    Returns:
        Integer array of shape (M,): index into ``uav_xyz`` or -1.
    """
    return serve(ground_xy, uav_xyz, radio, los_u)[0]


def serve(
    ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, los_u: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`associate` and the connection scores it gives, in one pass.

    Returns:
        (serving UAV of every device or -1, shape (M,); C_j of every UAV, shape (N,)): the
        scores are :func:`connection_scores` of the serving array.
    """
    m, n = len(ground_xy), len(uav_xyz)
    if n == 0 or m == 0:
        return np.full(m, UNSERVED, dtype=np.int64), np.zeros(n, dtype=np.int64)
    best, best_g = best_sinr(ground_xy, uav_xyz, radio, los_u)
    serving = np.where(best_g >= radio.threshold, best, UNSERVED)
    counts = np.bincount(serving[serving >= 0], minlength=n)
    over = np.flatnonzero(counts > radio.max_devices)
    if len(over):
        serving = _apply_cap(serving, best_g, over, radio.max_devices)
        counts[over] = radio.max_devices  # an over-full UAV keeps exactly cap devices
    return serving, counts


class _Scratch(threading.local):
    """Work arrays of the association, kept between calls, one set per thread.

    A fresh (M, N) float64 temporary of 16 UAVs x 1,600 devices is larger than malloc's mmap
    threshold, so each association mapped and unmapped its pages: about 380,000 page faults and
    0.8-1 s of system time in a `uavbs-des run scale/n16` (docs/PERFORMANCE.md, "Issue 40").
    Reused arrays give the same bits.
    """

    def __init__(self) -> None:
        self._bases: dict[tuple[str, type], np.ndarray] = {}
        self._views: dict[tuple[str, tuple[int, ...], type], np.ndarray] = {}

    def array(self, name: str, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        """A C-contiguous array of ``shape``, the same memory for a ``name`` while no larger
        one is asked for; its contents are undefined."""
        key = (name, shape, dtype)
        view = self._views.get(key)
        if view is None:  # a shape not seen since the last growth: a view of the base, kept
            size = math.prod(shape)
            base = self._bases.get((name, dtype))
            if base is None or base.size < size:
                base = self._bases[name, dtype] = np.empty(size, dtype=dtype)
                self._views = {k: v for k, v in self._views.items() if k[0] != name or k[2] != dtype}
            if len(self._views) > 64:  # the live UAVs and the devices change: keep a few shapes
                self._views.clear()
            view = self._views[key] = base[:size].reshape(shape)
        return view


_SCRATCH = _Scratch()


#: Devices x UAVs per block of the association: 512 KiB of float64, so the temporaries of one
#: block stay in the cache and the memory does not grow with M x N.
BLOCK_PAIRS = 1 << 16
#: Devices x UAVs from which the compiled kernel is loaded, if numba is there: small problems
#: never import numba (its import and the kernel's load take 0.5 CPU s). A process that has
#: loaded it (:func:`uavbs_des.models.kernels.preload`: a sweep's workers) runs it at any size.
KERNEL_PAIRS = 1 << 18


def best_sinr(
    ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, los_u: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Index of the strongest-SINR UAV of every point and that SINR.

    SINR_j = S_j / (T - S_j + noise) grows with S_j, so the strongest signal gives the
    strongest SINR and only one SINR per point needs computing. Points are taken in blocks of
    about :data:`BLOCK_PAIRS` point-UAV pairs; every point's row is computed as it would be
    in one (M, N) array, so the result does not depend on the block size. With numba (the
    ``fast`` extra), alpha = 2 and at least :data:`KERNEL_PAIRS` pairs, a compiled kernel
    gives the same bits (:mod:`uavbs_des.models.kernels`). With ``radio.interference``
    ``"bounded"`` (or ``"auto"`` from :data:`uavbs_des.models.bounded.AUTO_PAIRS` pairs) the
    interference is summed by :mod:`uavbs_des.models.bounded`: the same best UAV and the same
    side of gamma_th, the SINR within a relative 1 %.

    Beyond the paper's radio (:attr:`RadioParams.plain`) neither the kernel nor the bounded sum
    runs (``"bounded"`` raises ValueError): :func:`_best_sinr_general`, numpy, exact.
    """
    m, n = len(ground_xy), len(uav_xyz)
    radio.check_uavs(n)
    if not radio.plain:
        if radio.interference == "bounded":
            raise ValueError('interference "bounded" needs the paper\'s radio: free space, one channel, one power')
        return _best_sinr_general(ground_xy, uav_xyz, radio, los_u)
    mode = radio.interference
    if mode == "bounded" or (mode == "auto" and m * n >= bounded.AUTO_PAIRS):
        p = bounded.plan(ground_xy, uav_xyz, radio.path_loss_exponent)
        if p is not None:
            return bounded.best_sinr_bounded(ground_xy, uav_xyz, radio, p)[:2]
    best = np.empty(m, dtype=np.int64)
    best_g = np.empty(m)
    gx, gy = np.ascontiguousarray(ground_xy[:, 0]), np.ascontiguousarray(ground_xy[:, 1])
    # The kernel from KERNEL_PAIRS, or at any size once the process has loaded it (a worker).
    kernel = kernels.best_sinr_kernel(load=m * n >= KERNEL_PAIRS) if radio.path_loss_exponent == 2.0 else None
    if kernel is not None:
        ux, uy = np.ascontiguousarray(uav_xyz[:, 0]), np.ascontiguousarray(uav_xyz[:, 1])
        kernel(gx, gy, ux, uy, uav_xyz[:, 2] ** 2, radio.gain_w, radio.noise_w, best, best_g)
        return best, best_g
    rows = max(1, BLOCK_PAIRS // max(n, 1))
    scratch = _SCRATCH
    for a in range(0, m, rows):
        b = min(a + rows, m)
        if n <= FEW_UAVS:
            _best_of_few(gx[a:b], gy[a:b], uav_xyz, radio, best[a:b], best_g[a:b], scratch)
            continue
        rx = _received_power_into(gx[a:b], gy[a:b], uav_xyz, radio, scratch=scratch)
        k = rx.argmax(axis=1, out=best[a:b])
        # rx[arange, k] as a flat take: the same elements, no (M,) index arrays built
        flat = scratch.array("flat", (b - a,), np.int64)
        np.multiply(np.arange(b - a), n, out=flat)
        flat += k
        strongest = np.take(rx, flat, out=scratch.array("strongest", (b - a,)))
        total = np.add.reduce(rx, axis=1, out=scratch.array("total", (b - a,)))  # rx.sum(axis=1), no wrapper
        total -= strongest
        total += radio.noise_w
        np.divide(strongest, total, out=best_g[a:b])
    return best, best_g


def _best_sinr_general(
    ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams, los_u: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`best_sinr` for any radio, in blocks of about :data:`BLOCK_PAIRS` pairs (each
    point's row as in one (M, N) array, so the result does not depend on the block size).

    One channel: the strongest signal (the first of equal maxima) and S / (T - S + noise).
    K channels: the largest S_j / (T_channel(j) - S_j + noise), the first of equal maxima.
    """
    m, n = len(ground_xy), len(uav_xyz)
    best = np.empty(m, dtype=np.int64)
    best_g = np.empty(m)
    gx, gy = np.ascontiguousarray(ground_xy[:, 0]), np.ascontiguousarray(ground_xy[:, 1])
    rows = max(1, BLOCK_PAIRS // max(n, 1))
    for a in range(0, m, rows):
        b = min(a + rows, m)
        rx = _received_power_into(gx[a:b], gy[a:b], uav_xyz, radio, los_u=None if los_u is None else los_u[a:b])
        if radio.uav_channel is None:
            k = rx.argmax(axis=1)
            strongest = rx[np.arange(b - a), k]
            total = np.add.reduce(rx, axis=1)
            total -= strongest
            total += radio.noise_w
            best[a:b] = k
            np.divide(strongest, total, out=best_g[a:b])
            continue
        g = rx / (_channel_totals(rx, radio) - rx + radio.noise_w)
        k = g.argmax(axis=1)
        best[a:b] = k
        best_g[a:b] = g[np.arange(b - a), k]
    return best, best_g


def strongest_power(ground_xy: np.ndarray, uav_xyz: np.ndarray, radio: RadioParams) -> np.ndarray:
    """The strongest received power (W) of every point over the UAVs, shape (M,), in blocks of
    about :data:`BLOCK_PAIRS` pairs (no (M, N) array)."""
    radio.check_uavs(len(uav_xyz))
    m, n = len(ground_xy), len(uav_xyz)
    out = np.zeros(m)
    if n == 0:
        return out
    gx, gy = np.ascontiguousarray(ground_xy[:, 0]), np.ascontiguousarray(ground_xy[:, 1])
    rows = max(1, BLOCK_PAIRS // n)
    for a in range(0, m, rows):
        b = min(a + rows, m)
        out[a:b] = _received_power_into(gx[a:b], gy[a:b], uav_xyz, radio).max(axis=1)
    return out


#: Up to this many UAVs numpy sums a device's row of received powers in order, term after
#: term (from 8 on, in its pairwise blocks), so :func:`_best_of_few` can sum UAV by UAV.
FEW_UAVS = 7


def _best_of_few(
    gx: np.ndarray,
    gy: np.ndarray,
    uav_xyz: np.ndarray,
    radio: RadioParams,
    best: np.ndarray,
    best_g: np.ndarray,
    scratch: _Scratch,
) -> None:
    """:func:`best_sinr` of a block for at most :data:`FEW_UAVS` UAVs, into ``best`` and ``best_g``
    (``scratch``: the work arrays).

    The same numbers, bit for bit, on the transposed (N, M) array: one pass per UAV over
    contiguous rows instead of a reduction over rows of N entries, a third faster at the
    paper's 4 UAVs. The strongest signal is kept by strict comparison, so ties go to the lower
    index as with argmax; the total adds the UAVs in index order, as numpy's sum does for fewer
    than 8 terms (tests/models/test_downlink.py pins it).
    """
    rx = _received_power_into(gx, gy, uav_xyz, radio, by_uav=True, scratch=scratch)
    best[:] = 0
    m = len(gx)
    strongest, total = scratch.array("strongest", (m,)), scratch.array("total", (m,))
    strongest[:] = rx[0]
    total[:] = rx[0]
    above = scratch.array("above", (m,), np.bool_)
    for j in range(1, len(rx)):
        r = rx[j]
        np.greater(r, strongest, out=above)
        best[above] = j
        np.maximum(strongest, r, out=strongest)
        total += r
    total -= strongest
    total += radio.noise_w
    np.divide(strongest, total, out=best_g)


def _apply_cap(serving: np.ndarray, best_g: np.ndarray, over: np.ndarray, cap: int) -> np.ndarray:
    """Keep, for each UAV in ``over``, the ``cap`` devices of strongest SINR; the rest go unserved.

    One sort for all of them: by UAV, then decreasing SINR; stable, so equal SINRs keep device
    order.
    """
    serving = serving.copy()
    full = np.zeros(int(serving.max()) + 1, dtype=bool)
    full[over] = True
    mine = np.flatnonzero(full[np.maximum(serving, 0)] & (serving >= 0))
    order = mine[np.lexsort((-best_g[mine], serving[mine]))]
    owner = serving[order]
    first = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    rank = np.arange(len(order)) - np.repeat(first, np.diff(np.r_[first, len(order)]))
    serving[order[rank >= cap]] = UNSERVED
    return serving


def connection_scores(serving: np.ndarray, n_uavs: int) -> np.ndarray:
    """C_j, the number of devices each UAV serves (Eq. 2), shape (n_uavs,)."""
    return np.bincount(serving[serving >= 0], minlength=n_uavs)


def coverage_grid(width_m: float, height_m: float, cell_m: float) -> tuple[np.ndarray, float]:
    """Cell centres of a raster of the area and the area of one cell.

    Returns:
        (centres of shape (K, 2) in m, cell area in km^2).
    """
    nx_ = max(1, int(round(width_m / cell_m)))
    ny_ = max(1, int(round(height_m / cell_m)))
    cx = (np.arange(nx_) + 0.5) * (width_m / nx_)
    cy = (np.arange(ny_) + 0.5) * (height_m / ny_)
    xx, yy = np.meshgrid(cx, cy, indexing="xy")
    cell_km2 = (width_m / nx_) * (height_m / ny_) / 1e6
    return np.column_stack([xx.ravel(), yy.ravel()]), cell_km2


def area_covered_km2(grid_xy: np.ndarray, cell_km2: float, uav_xyz: np.ndarray, radio: RadioParams) -> float:
    """Ground area (km^2) whose best SINR is >= gamma_th, estimated on a raster.

    The per-UAV cap does not shrink coverage: it is a property of the signal, not of the load.
    The raster's points have no LoS draws: with ``radio.los = "bernoulli"`` they see the mean
    path loss.
    """
    if len(uav_xyz) == 0:
        return 0.0
    _, best = best_sinr(grid_xy, uav_xyz, radio)
    return float(np.count_nonzero(best >= radio.threshold)) * cell_km2
