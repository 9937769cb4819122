"""The bounded interference (uavbs_des.models.bounded) against the exact sum, in both its
implementations: numpy (every install) and the compiled kernel (the fast extra, alpha = 2).
tests/models/test_bounded_numpy.py holds the two against each other, bit for bit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import requires
from hypothesis import given, settings
from hypothesis import strategies as st

from uavbs_des.models import bounded
from uavbs_des.models.downlink import RadioParams, best_sinr, serve


@pytest.fixture(autouse=True, params=["numpy", pytest.param("numba", marks=requires("numba"))])
def implementation(request, monkeypatch):
    """Every test of this file runs with numpy's bounded sum and with the compiled kernel."""
    if request.param == "numpy":
        monkeypatch.setattr(bounded.kernels, "bounded_kernel", lambda: None)
    return request.param


RADIO = RadioParams(0.1, -38.46, 2.0, 10 ** (-107 / 10) / 1000, -2.5, 1000)


def layout(seed: int, n: int, m: int, side: float):
    rng = np.random.default_rng(seed)
    g = rng.uniform(0, side, (m, 2))
    u = np.column_stack([rng.uniform(0, side, (n, 2)), rng.uniform(200, 400, n)])
    return g, u


def forced_plan(g: np.ndarray, radius: float, b: int, alpha: float = 2.0) -> bounded.Plan:
    """A plan with a small radius, so that most UAVs are far even in a small test."""
    cell = bounded.cell_ratio(alpha) * radius
    w, h = np.ptp(g[:, 0]), np.ptp(g[:, 1])
    nbx, nby = math.ceil(w / (b * cell)) or 1, math.ceil(h / (b * cell)) or 1
    return bounded.Plan(g[:, 0].min(), g[:, 1].min(), cell, b, nbx, nby, radius, bounded.EPS, 0.0, 0.0)


def test_the_error_bound_is_the_formula_worked_out():
    # 1.5 q^2 (1 + sqrt(2) q)^2 at alpha = 2; q = 0.1: 1.5 * 0.01 * 1.141421^2 = 0.0195425
    assert bounded.error_bound(0.1, 2.0) == pytest.approx(0.0195425, rel=1e-5)
    # alpha = 4 (k = 2): 0.5 q^2 * 2 * 5 * (1 + sqrt(2) q)^4 = 5 * 0.01 * 1.697399 = 0.0848700
    assert bounded.error_bound(0.1, 4.0) == pytest.approx(0.0848700, rel=1e-5)
    q = bounded.cell_ratio(2.0)
    assert bounded.error_bound(q, 2.0) <= bounded.EPS < bounded.error_bound(q * 1.001, 2.0)
    assert bounded.sinr_error_bound() == pytest.approx(0.01 / 0.99)


@pytest.mark.parametrize("alpha", [2.0, 3.0, 4.0])
def test_bilinear_interpolation_of_one_far_uav_stays_inside_the_bound(alpha):
    # The worst case of the proof: one UAV exactly R from a cell's nearest edge, at any height.
    radius = 1000.0
    c = bounded.cell_ratio(alpha) * radius
    t = np.linspace(0, 1, 101)
    tx, ty = np.meshgrid(t, t)
    for h in (0.0, 100.0, 400.0):
        for ux, uy in ((-radius, c / 2), (-radius, -radius), (-radius * 0.8, -radius * 0.6)):

            def f(x, y, ux=ux, uy=uy, h=h):
                return ((x - ux) ** 2 + (y - uy) ** 2 + h * h) ** (-alpha / 2)

            corners = [f(0, 0), f(c, 0), f(0, c), f(c, c)]
            interp = (1 - tx) * (1 - ty) * corners[0] + tx * (1 - ty) * corners[1]
            interp += (1 - tx) * ty * corners[2] + tx * ty * corners[3]
            exact = f(tx * c, ty * c)
            assert np.max(np.abs(interp / exact - 1)) <= bounded.EPS


def compare(g, u, radio, plan):
    be, ge = best_sinr(g, u, replace(radio, interference="exact"))
    out = bounded.best_sinr_bounded(g, u, radio, plan)
    assert out is not None
    bb, gb, exact = out
    return be, ge, bb, gb, exact


@pytest.mark.parametrize(
    ("seed", "n", "m", "side", "radius", "b"),
    [(1, 20, 3000, 3000.0, 400.0, 2), (2, 60, 20000, 6000.0, 700.0, 4), (3, 200, 100000, 15811.0, 1500.0, 8)],
)
def test_bounded_matches_exact_on_random_layouts(seed, n, m, side, radius, b):
    g, u = layout(seed, n, m, side)
    plan = forced_plan(g, radius, b)
    be, ge, bb, gb, exact = compare(g, u, RADIO, plan)
    assert np.array_equal(bb, be)  # the nearest UAV, the same received powers, the same ties
    rel = gb / ge - 1
    assert np.max(np.abs(rel)) <= bounded.sinr_error_bound()
    assert np.max(np.abs(rel)) > 1e-9  # far UAVs were interpolated, not summed
    side_e, side_b = ge >= RADIO.threshold, gb >= RADIO.threshold
    assert np.array_equal(side_e, side_b)  # who reaches gamma_th is exact
    # The association with the cap (over-full UAVs rank by the bounded SINRs).
    capped = replace(RADIO, max_devices=max(5, m // n // 4))
    se, _ = serve(g, u, capped)
    out_serving = serve_with_plan(g, u, capped, plan)
    assert np.mean(se == out_serving) >= 0.9999
    assert abs(np.mean(se >= 0) - np.mean(out_serving >= 0)) <= 0.001


def serve_with_plan(g, u, radio, plan):
    """serve() with the bounded SINRs of ``plan`` (what serve does in bounded mode)."""
    from uavbs_des.models import downlink as channel

    best, best_g, _ = bounded.best_sinr_bounded(g, u, radio, plan)
    original = channel.best_sinr
    try:
        channel.best_sinr = lambda *_a: (best, best_g)
        return channel.serve(g, u, radio)[0]
    finally:
        channel.best_sinr = original


@pytest.mark.parametrize("alpha", [3.0, 4.0])
def test_other_path_loss_exponents_stay_inside_their_bound(alpha):
    g, u = layout(7, 40, 8000, 4000.0)
    radio = replace(RADIO, path_loss_exponent=alpha, attenuation_db=-20.0)
    be, ge, bb, gb, _ = compare(g, u, radio, forced_plan(g, 500.0, 4, alpha))
    assert np.array_equal(bb, be)
    assert np.max(np.abs(gb / ge - 1)) <= bounded.sinr_error_bound()


def test_a_device_the_bound_cannot_place_is_summed_exactly():
    # Put the threshold at the median SINR: many devices sit within 1 % of it.
    g, u = layout(4, 60, 20000, 6000.0)
    _, ge = best_sinr(g, u, RADIO)
    radio = replace(RADIO, sinr_threshold_db=10 * np.log10(np.median(ge)))
    be, ge, bb, gb, exact = compare(g, u, radio, forced_plan(g, 700.0, 4))
    assert exact > 0
    near = np.abs(gb / ge - 1) < 1e-12
    assert near.sum() >= exact  # those devices carry the exact SINR (to rounding)
    assert np.array_equal(ge >= radio.threshold, gb >= radio.threshold)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 30),
    m=st.integers(1, 400),
    radius=st.floats(50.0, 2000.0),
    b=st.sampled_from([1, 2, 4]),
)
def test_the_nearest_uav_and_the_threshold_side_are_exact_for_any_layout(seed, n, m, radius, b):
    rng = np.random.default_rng(seed)
    side = rng.uniform(100.0, 5000.0)
    g = rng.uniform(0, side, (m, 2))
    u = np.column_stack([rng.uniform(-side / 4, side * 1.25, (n, 2)), rng.uniform(0.0, 400.0, n)])
    be, ge, bb, gb, _ = compare(g, u, RADIO, forced_plan(g, radius, b))
    assert np.array_equal(bb, be)
    assert np.array_equal(ge >= RADIO.threshold, gb >= RADIO.threshold)
    assert np.max(np.abs(gb / ge - 1)) <= bounded.sinr_error_bound()


def test_auto_is_exact_below_its_pairs_and_plans_only_where_it_saves():
    g, u = layout(5, 4, 400, 1000.0)
    auto = replace(RADIO, interference="auto")
    for a, b in zip(best_sinr(g, u, auto), best_sinr(g, u, RADIO), strict=True):
        assert np.array_equal(a, b)  # the paper's size: the exact bits
    assert bounded.plan(g, u, 2.0) is None  # too small to save anything
    g, u = layout(6, 1000, 1_000_000, 50_000.0)
    p = bounded.plan(g, u, 2.0)
    assert p is not None and p.work < 0.2 * p.exact_work
