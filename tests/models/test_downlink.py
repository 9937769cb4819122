"""Downlink SINR (Eq. 1), association with threshold and per-UAV cap, and ground coverage."""

import dataclasses
import math

import numpy as np
import pytest
from conftest import needs
from hypothesis import given, settings
from hypothesis import strategies as st

from uavbs_des.models.downlink import (
    UNSERVED,
    RadioParams,
    area_covered_km2,
    associate,
    connection_scores,
    coverage_grid,
    received_power,
    serve,
    sinr,
)


def radio(**kw) -> RadioParams:
    base = dict(
        tx_power_w=1.0,
        attenuation_db=-30.0,
        path_loss_exponent=2.0,
        noise_w=1e-10,
        sinr_threshold_db=0.0,
        max_devices=150,
    )
    base.update(kw)
    return RadioParams(**base)


def pts(*rows) -> np.ndarray:
    return np.array(rows, dtype=float).reshape(len(rows), -1)


def test_gain_and_threshold_conversions():
    r = radio(tx_power_w=0.5, attenuation_db=-20.0, sinr_threshold_db=-3.0)
    assert r.gain_w == pytest.approx(0.5 * 0.01)
    assert r.threshold == pytest.approx(0.501187, rel=1e-5)


def test_one_uav_one_device_by_hand():
    # d^2 = 30^2 + 40^2 + 120^2 = 16900 (d = 130 m); gain = 1 W * 10^-3 = 1e-3 W.
    r = radio()
    g = pts([0.0, 0.0])
    u = pts([30.0, 40.0, 120.0])
    assert received_power(g, u, r)[0, 0] == pytest.approx(1e-3 / 16900, rel=1e-12)
    expected = 1e-3 / 16900 / 1e-10  # 591.7..., no interferer
    assert sinr(g, u, r)[0, 0] == pytest.approx(expected, rel=1e-12)
    assert sinr(g, u, r).shape == (1, 1)
    assert associate(g, u, r).tolist() == [0]


def test_path_loss_exponent_three_by_hand():
    r = radio(path_loss_exponent=3.0)
    g = pts([0.0, 0.0])
    u = pts([30.0, 40.0, 120.0])
    assert received_power(g, u, r)[0, 0] == pytest.approx(1e-3 / 130.0**3, rel=1e-12)
    assert sinr(g, u, r)[0, 0] == pytest.approx(1e-3 / 130.0**3 / 1e-10, rel=1e-12)


def test_path_loss_exponent_non_integer():
    r = radio(path_loss_exponent=2.5)
    g = pts([0.0, 0.0])
    u = pts([30.0, 40.0, 120.0])
    assert received_power(g, u, r)[0, 0] == pytest.approx(1e-3 * 130.0**-2.5, rel=1e-12)


def test_two_uavs_interference_by_hand():
    # Device at the origin; UAV 0 at d^2 = 100^2 + 100^2, UAV 1 at d^2 = 300^2 + 100^2.
    r = radio(noise_w=1e-9, sinr_threshold_db=-20.0)
    g = pts([0.0, 0.0])
    u = pts([100.0, 0.0, 100.0], [0.0, 300.0, 100.0])
    s0, s1 = 1e-3 / 2e4, 1e-3 / 1e5
    got = sinr(g, u, r)[0]
    assert got[0] == pytest.approx(s0 / (s1 + 1e-9), rel=1e-12)
    assert got[1] == pytest.approx(s1 / (s0 + 1e-9), rel=1e-12)
    assert associate(g, u, r).tolist() == [0]
    # Swap the UAVs: the same physical UAV serves, now as index 1.
    assert associate(g, u[::-1], r).tolist() == [1]


def test_symmetric_device_goes_to_lower_index():
    r = radio(sinr_threshold_db=-10.0)  # SINR = S/(S+N) < 1, above 0.1
    g = pts([500.0, 500.0], [450.0, 500.0])
    u = pts([400.0, 500.0, 200.0], [600.0, 500.0, 200.0])
    s = sinr(g, u, r)
    assert s[0, 0] == s[0, 1]
    assert s[0, 0] > r.threshold
    # Device 0 is equidistant: lower index. Device 1 is nearer UAV 0.
    assert associate(g, u, r).tolist() == [0, 0]
    # With the UAVs swapped, the equidistant device still goes to index 0, the other to index 1.
    assert associate(g, u[::-1], r).tolist() == [0, 1]


def test_threshold_boundary_is_inclusive():
    # 0 dB -> threshold exactly 1.0; gain 1 W, d^2 = 4 -> rx = 0.25; noise 0.25 -> SINR exactly 1.0.
    r = radio(attenuation_db=0.0, noise_w=0.25, sinr_threshold_db=0.0)
    g = pts([0.0, 0.0])
    u = pts([0.0, 0.0, 2.0])
    assert sinr(g, u, r)[0, 0] == 1.0
    assert associate(g, u, r).tolist() == [0]
    just_above = radio(attenuation_db=0.0, noise_w=float(np.nextafter(0.25, 1.0)), sinr_threshold_db=0.0)
    assert associate(g, u, just_above).tolist() == [UNSERVED]


def test_below_threshold_unserved():
    r = radio(noise_w=1e-6)  # SINR = 1e-3 / 16900 / 1e-6 ~ 0.059 < 1
    assert associate(pts([0.0, 0.0]), pts([30.0, 40.0, 120.0]), r).tolist() == [UNSERVED]


def test_cap_keeps_strongest_and_drops_the_rest():
    r = radio(max_devices=3)
    u = pts([0.0, 0.0, 100.0])
    # Distances from the UAV's ground point, in a scrambled device order.
    dist = [40.0, 10.0, 50.0, 20.0, 30.0]
    g = pts(*[[d, 0.0] for d in dist])
    serving = associate(g, u, r)
    # The three nearest (10, 20, 30 m: devices 1, 3, 4) are kept.
    assert serving.tolist() == [UNSERVED, 0, UNSERVED, 0, 0]
    assert connection_scores(serving, 1).tolist() == [3]
    # Without a cap all five are served.
    assert associate(g, u, radio(max_devices=150)).tolist() == [0] * 5


def test_cap_is_per_uav_and_dropped_devices_do_not_fall_back():
    r = radio(max_devices=2, sinr_threshold_db=-40.0)
    u = pts([0.0, 0.0, 100.0], [5000.0, 0.0, 100.0])
    g = pts([0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [5000.0, 0.0], [4990.0, 0.0])
    s = sinr(g, u, r)
    # Device 2 would also pass the threshold towards UAV 1, but it wanted UAV 0, which is full.
    assert s[2, 1] >= r.threshold
    assert associate(g, u, r).tolist() == [0, 0, UNSERVED, 1, 1]


def test_cap_ties_keep_device_order():
    r = radio(max_devices=2)
    u = pts([0.0, 0.0, 100.0])
    g = pts([10.0, 0.0], [0.0, 10.0], [-10.0, 0.0], [0.0, -10.0])  # all the same SINR
    assert associate(g, u, r).tolist() == [0, 0, UNSERVED, UNSERVED]


def test_no_uavs_or_no_devices():
    r = radio()
    g = pts([0.0, 0.0], [1.0, 1.0], [2.0, 2.0])
    out = associate(g, np.zeros((0, 3)), r)
    assert out.tolist() == [UNSERVED] * 3
    assert out.dtype.kind == "i"
    assert associate(np.zeros((0, 2)), pts([0.0, 0.0, 100.0]), r).shape == (0,)
    assert area_covered_km2(*coverage_grid(100.0, 100.0, 10.0), np.zeros((0, 3)), r) == 0.0


def test_connection_scores_counts_per_uav():
    serving = np.array([0, 2, 2, UNSERVED, 0, 2])
    assert connection_scores(serving, 4).tolist() == [2, 0, 3, 0]
    assert connection_scores(np.array([UNSERVED, UNSERVED]), 2).tolist() == [0, 0]


def test_coverage_grid_cells():
    xy, cell = coverage_grid(1000.0, 500.0, 50.0)
    assert xy.shape == (20 * 10, 2)
    assert cell == pytest.approx(0.0025)
    assert cell * len(xy) == pytest.approx(0.5)
    assert xy[:, 0].min() == pytest.approx(25.0)
    assert xy[:, 0].max() == pytest.approx(975.0)
    assert xy[:, 1].max() == pytest.approx(475.0)
    # A size that is not a multiple of the cell: round(1000/300) = 3 cells of 333.3 m, covering the area.
    xy, cell = coverage_grid(1000.0, 1000.0, 300.0)
    assert len(xy) == 9
    assert cell * 9 == pytest.approx(1.0)


@pytest.mark.parametrize(("alpha", "threshold_db", "h"), [(2.0, 0.0, 200.0), (2.0, 3.0, 150.0), (3.0, -2.0, 250.0)])
def test_single_uav_noise_limited_disc(alpha, threshold_db, h):
    """One UAV, no interference: SINR >= th  <=>  d^2 <= (gain / (noise th))^(2/alpha), a ground disc.

    The radius is r^2 = (gain/(noise th))^(2/alpha) - h^2; the noise is chosen to give r ~ 300 m.
    Raster error: any misclassified cell meets the circle, so its centre lies within half a cell
    diagonal c/sqrt(2) of it; the error is at most the annulus area 2 sqrt(2) pi r c.
    """
    th = 10 ** (threshold_db / 10)
    target_d2 = 300.0**2 + h**2
    noise = 1.0 / (th * target_d2 ** (alpha / 2))
    r = radio(attenuation_db=0.0, noise_w=noise, sinr_threshold_db=threshold_db, path_loss_exponent=alpha)
    r2 = (r.gain_w / (noise * r.threshold)) ** (2 / alpha) - h**2
    exact_km2 = math.pi * r2 / 1e6
    c = 2.0
    grid, cell_km2 = coverage_grid(1000.0, 1000.0, c)
    est = area_covered_km2(grid, cell_km2, pts([500.0, 500.0, h]), r)
    bound_km2 = 2 * math.sqrt(2) * math.pi * math.sqrt(r2) * c / 1e6
    assert bound_km2 < 0.02 * exact_km2  # the check is tight enough to mean something
    assert abs(est - exact_km2) <= bound_km2
    # The cap is about load, not signal: it does not shrink the area.
    capped = dataclasses.replace(r, max_devices=1)
    assert area_covered_km2(grid, cell_km2, pts([500.0, 500.0, h]), capped) == est


def test_coverage_is_whole_area_when_everything_passes():
    r = radio(sinr_threshold_db=-200.0)
    grid, cell = coverage_grid(1000.0, 1000.0, 100.0)
    assert area_covered_km2(grid, cell, pts([0.0, 0.0, 300.0]), r) == pytest.approx(1.0)
    r = radio(sinr_threshold_db=200.0)
    assert area_covered_km2(grid, cell, pts([0.0, 0.0, 300.0]), r) == 0.0


# --- properties ----------------------------------------------------------------------------


def sinr_by_loops(ground, uavs, r: RadioParams) -> np.ndarray:
    """Eq. 1 written out device by device, UAV by UAV."""
    out = np.zeros((len(ground), len(uavs)))
    for i, (x, y) in enumerate(ground):
        rx = [r.gain_w * ((x - ux) ** 2 + (y - uy) ** 2 + uh**2) ** (-r.path_loss_exponent / 2) for ux, uy, uh in uavs]
        for j in range(len(uavs)):
            out[i, j] = rx[j] / (sum(rx[z] for z in range(len(uavs)) if z != j) + r.noise_w)
    return out


coord = st.integers(0, 20).map(lambda k: 50.0 * k)  # a coarse lattice, so exact ties happen
layouts = st.tuples(
    st.lists(st.tuples(coord, coord), min_size=0, max_size=40),
    st.lists(st.tuples(coord, coord, st.sampled_from([100.0, 200.0, 300.0])), min_size=0, max_size=5),
    st.integers(1, 8),
    st.floats(-12.0, 12.0),
    st.sampled_from([2.0, 2.7, 3.0]),
)


@settings(max_examples=150, deadline=None)
@given(layouts)
def test_association_invariants(layout):
    ground_l, uav_l, cap, th_db, alpha = layout
    r = RadioParams(
        tx_power_w=0.1,
        attenuation_db=-38.46,
        path_loss_exponent=alpha,
        noise_w=10 ** (-107.0 / 10) / 1000,  # -107 dBm
        sinr_threshold_db=th_db,
        max_devices=cap,
    )
    ground = np.array(ground_l, dtype=float).reshape(-1, 2)
    uavs = np.array(uav_l, dtype=float).reshape(-1, 3)
    serving, scores = serve(ground, uavs, r)
    m, n = len(ground), len(uavs)
    assert np.array_equal(associate(ground, uavs, r), serving)
    assert scores.shape == (n,) and np.array_equal(scores, connection_scores(serving, n))  # capped or not
    assert serving.shape == (m,)
    assert np.all((serving == UNSERVED) | ((serving >= 0) & (serving < n)))
    if n == 0:
        assert np.all(serving == UNSERVED)
        return
    s = sinr(ground, uavs, r)
    if m:
        np.testing.assert_allclose(s, sinr_by_loops(ground_l, uav_l, r), rtol=1e-9)
    counts = connection_scores(serving, n)
    assert counts.max(initial=0) <= cap
    best = s.argmax(axis=1) if m else np.zeros(0, int)
    best_g = s.max(axis=1) if m else np.zeros(0)
    for i in range(m):
        j = serving[i]
        if j != UNSERVED:
            assert s[i, j] >= r.threshold  # every served device passes the threshold
            assert j == best[i]  # ... and is served by its strongest UAV (lowest index on ties)
        elif best_g[i] >= r.threshold:
            # Unserved although it passes: its UAV must be full of devices at least as strong.
            b = best[i]
            assert counts[b] == cap
            assert np.all(best_g[serving == b] >= best_g[i])


def _associate_in_one_array(ground: np.ndarray, uavs: np.ndarray, r: RadioParams) -> np.ndarray:
    """The association as first written: one (M, N) array, a sort per over-full UAV."""
    rx = received_power(ground, uavs, r)
    best = rx.argmax(axis=1)
    strongest = rx[np.arange(len(rx)), best]
    best_g = strongest / (rx.sum(axis=1) - strongest + r.noise_w)
    serving = np.where(best_g >= r.threshold, best, UNSERVED)
    for j in range(len(uavs)):
        mine = np.flatnonzero(serving == j)
        serving[mine[np.argsort(-best_g[mine], kind="stable")[r.max_devices :]]] = UNSERVED
    return serving


@pytest.mark.parametrize("block_pairs", [1, 7, 64, 1 << 16])
def test_association_in_blocks_is_the_one_array_association_bit_for_bit(monkeypatch, block_pairs):
    from uavbs_des.models import downlink as channel

    monkeypatch.setattr(channel, "BLOCK_PAIRS", block_pairs)
    rng = np.random.default_rng(5)
    ground = rng.uniform(0.0, 3000.0, (3001, 2))
    ground[:300] = ground[0]  # equal SINRs: the cap keeps them in device order
    uavs = np.column_stack([rng.uniform(0.0, 3000.0, (37, 2)), rng.uniform(200.0, 400.0, 37)])
    for alpha, cap in ((2.0, 40), (2.7, 150), (3.0, 5)):
        # Interference-limited (tiny noise), so the cap binds whatever alpha.
        r = radio(noise_w=1e-18, path_loss_exponent=alpha, max_devices=cap, sinr_threshold_db=-6.0)
        expected = _associate_in_one_array(ground, uavs, r)
        assert (connection_scores(expected, 37) == cap).any()  # the cap binds
        assert np.array_equal(associate(ground, uavs, r), expected)
        _, g_blocks = channel.best_sinr(ground, uavs, r)
        rx = received_power(ground, uavs, r)
        strongest = rx.max(axis=1)
        assert np.array_equal(g_blocks, strongest / (rx.sum(axis=1) - strongest + r.noise_w))


@pytest.mark.parametrize("alpha", [2.0, 2.7])
def test_the_few_uavs_path_is_the_one_array_sinr_bit_for_bit(alpha):
    # Up to FEW_UAVS the best SINR is computed UAV by UAV on the transposed array; it must be
    # the (M, N) array's argmax and strongest / (sum - strongest + noise), to the last bit.
    from uavbs_des.models import downlink as channel

    rng = np.random.default_rng(3)
    r = radio(noise_w=1e-13, path_loss_exponent=alpha)
    for trial in range(400):
        n = int(rng.integers(1, channel.FEW_UAVS + 1))
        ground = rng.uniform(0.0, 1000.0, (int(rng.integers(1, 300)), 2))
        uavs = np.column_stack([rng.uniform(0.0, 1000.0, (n, 2)), rng.uniform(200.0, 400.0, n)])
        if trial % 3 == 0:
            uavs[1:] = uavs[0]  # equal signals: the lower index wins
        if trial % 4 == 0:
            ground, uavs = np.round(ground, -1), np.round(uavs, -1)
        rx = received_power(ground, uavs, r)
        k = rx.argmax(axis=1)
        strongest = rx[np.arange(len(rx)), k]
        best, g = channel.best_sinr(ground, uavs, r)
        assert np.array_equal(best, k)
        assert g.tobytes() == (strongest / (rx.sum(axis=1) - strongest + r.noise_w)).tobytes()


def test_numbas_pairwise_sum_is_numpys_sum_bit_for_bit():
    needs("numba")
    from uavbs_des.models._numba_kernels import _pairwise_sum

    rng = np.random.default_rng(8)
    for n in [*range(1, 140), 255, 256, 257, 1000, 1024, 1031, 4097, 10_000]:
        # Terms over 15 orders of magnitude, so that the order of the additions shows.
        row = rng.uniform(0.0, 1.0, n) ** 8 * 10.0 ** rng.integers(-12, 3, n)
        assert _pairwise_sum(row, 0, n) == row.sum(), n


def test_the_compiled_association_is_the_numpy_one_bit_for_bit(monkeypatch):
    needs("numba")
    from uavbs_des.models import downlink as channel
    from uavbs_des.models import kernels

    assert kernels.best_sinr_kernel() is not None
    rng = np.random.default_rng(9)
    for trial in range(12):
        n, m = int(rng.integers(1, 400)), int(rng.integers(1, 3000))
        side = float(rng.uniform(300.0, 30000.0))
        r = radio(attenuation_db=-38.46, tx_power_w=0.1, noise_w=10 ** (-13.7), max_devices=int(rng.integers(1, 200)),
                  sinr_threshold_db=float(rng.uniform(-8.0, 3.0)))  # fmt: skip
        ground = rng.uniform(0.0, side, (m, 2))
        uavs = np.column_stack([rng.uniform(0.0, side, (n, 2)), rng.uniform(200.0, 400.0, n)])
        if trial % 3 == 0:
            uavs[n // 2 :] = uavs[0]  # equal signals: the first strongest wins in both
        monkeypatch.setattr(kernels, "best_sinr_kernel", lambda load=True: None)
        numpy_best, numpy_g = channel.best_sinr(ground, uavs, r)
        numpy_serving = associate(ground, uavs, r)
        monkeypatch.undo()
        monkeypatch.setattr(channel, "KERNEL_PAIRS", 0)
        best, g = channel.best_sinr(ground, uavs, r)
        assert np.array_equal(best, numpy_best) and np.array_equal(g, numpy_g)
        assert np.array_equal(associate(ground, uavs, r), numpy_serving)
