"""The air-to-ground channel (Al-Hourani, Kandeepan & Lardner 2014): its formulas against numbers
worked out by hand, the paper's optimal-altitude result, and the downlink that uses it."""

import math

import numpy as np
import pytest

from uavbs_des.models import air_to_ground as a2g
from uavbs_des.models import config
from uavbs_des.models.downlink import RadioParams, best_sinr, received_power, serve, sinr

URBAN = a2g.ENVIRONMENTS["urban"]


def test_the_four_environments_of_the_paper():
    got = {k: (e.a, e.b, e.eta_los_db, e.eta_nlos_db) for k, e in a2g.ENVIRONMENTS.items()}
    assert got == {
        "suburban": (4.88, 0.43, 0.1, 21.0),
        "urban": (9.61, 0.16, 1.0, 20.0),
        "dense_urban": (12.08, 0.11, 1.6, 23.0),
        "high_rise_urban": (27.23, 0.08, 2.3, 34.0),
    }


def test_los_probability_by_hand():
    # urban, theta = 45 deg: exp(-0.16 (45 - 9.61)) = exp(-5.6624) = 0.0034743;
    # 9.61 x that = 0.033388; P = 1 / 1.033388 = 0.967691.
    assert a2g.los_probability(45.0, URBAN) == pytest.approx(1 / (1 + 9.61 * math.exp(-5.6624)), rel=1e-12)
    assert a2g.los_probability(45.0, URBAN) == pytest.approx(0.967691, abs=2e-6)
    # at theta = a the exponential is 1: P = 1 / (1 + a)
    assert a2g.los_probability(9.61, URBAN) == pytest.approx(1 / 10.61, rel=1e-12)
    # suburban at 90 deg: exp(-0.43 x 85.12) = 1.31e-16: P = 1 - 6.4e-16
    assert a2g.los_probability(90.0, a2g.ENVIRONMENTS["suburban"]) == pytest.approx(1.0, abs=1e-14)


def test_elevation_and_free_space_loss_by_hand():
    # r = 300 m, h = 300 m: 45 deg; r = 0: straight below, 90 deg.
    assert a2g.elevation_deg(300.0, 300.0) == pytest.approx(45.0, abs=1e-12)
    assert a2g.elevation_deg(0.0, 200.0) == pytest.approx(90.0, abs=1e-12)
    # FSPL at 2 GHz and 1 m: 20 log10(4 pi 2e9 / 299792458) = 38.4684 dB (the default
    # attenuation_db of the free-space channel, -38.46 dB, is the same to 0.01 dB).
    assert a2g.fspl_db(1.0, 2e9) == pytest.approx(38.4684, abs=1e-4)
    assert a2g.fspl_db(1000.0, 2e9) == pytest.approx(38.4684 + 60.0, abs=1e-4)
    assert 10 * math.log10(a2g.gain_at_1m(2e9)) == pytest.approx(-38.4684, abs=1e-4)


def test_mean_path_loss_by_hand():
    # urban, r = h = 300 m: d = 424.264 m, FSPL = 38.4684 + 20 log10(424.264) = 38.4684 + 52.5527
    # = 91.0211 dB; P_LoS(45) = 0.967692: excess = 0.967692 x 1 + 0.032308 x 20 = 1.61385 dB.
    p = 1 / (1 + 9.61 * math.exp(-0.16 * (45 - 9.61)))
    fspl = 20 * math.log10(4 * math.pi * 2e9 * math.hypot(300, 300) / 299_792_458)
    assert fspl == pytest.approx(91.0211, abs=1e-4)
    assert p * 1.0 + (1 - p) * 20.0 == pytest.approx(1.61385, abs=1e-5)
    assert a2g.mean_path_loss_db(300.0, 300.0, URBAN, 2e9) == pytest.approx(fspl + p + (1 - p) * 20, rel=1e-12)
    assert a2g.mean_path_loss_db(300.0, 300.0, URBAN, 2e9) == pytest.approx(92.6350, abs=1e-4)


def test_bernoulli_excess_loss_by_hand():
    theta = np.array([45.0, 45.0, 9.61])
    u = np.array([0.5, 0.99, 0.05])  # P_LoS: 0.9677, 0.9677, 0.0943
    assert a2g.excess_loss_db(theta, URBAN, u).tolist() == [1.0, 20.0, 1.0]


def coverage_radius(h: float, pl_max: float, env: a2g.Environment) -> float:
    """The largest r with the mean path loss at (r, h) <= pl_max (0 if none), by bisection on the
    ring where the loss crosses pl_max outward (the loss grows with r at these altitudes)."""
    if a2g.mean_path_loss_db(0.0, h, env, 2e9) > pl_max:
        return 0.0
    lo, hi = 0.0, 1e5
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if a2g.mean_path_loss_db(mid, h, env, 2e9) <= pl_max else (lo, mid)
    return lo


@pytest.mark.parametrize("name", sorted(a2g.ENVIRONMENTS))
@pytest.mark.parametrize("pl_max", [100.0, 110.0])
def test_the_altitude_of_largest_coverage_is_the_papers(name: str, pl_max: float):
    """The paper's result: the altitude that maximises the coverage radius for a maximum path
    loss sees the coverage edge at the optimal elevation angle it reports (h = R tan theta_opt),
    whatever PL_max. Searched here by brute force over h on this module's mean path loss."""
    env = a2g.ENVIRONMENTS[name]
    hs = np.linspace(10.0, 20_000.0, 4000)
    radii = np.array([coverage_radius(h, pl_max, env) for h in hs])
    k = int(radii.argmax())
    fine = np.linspace(hs[max(k - 1, 0)], hs[k + 1], 201)  # refine between the neighbours
    fr = np.array([coverage_radius(h, pl_max, env) for h in fine])
    h_opt, r_opt = float(fine[fr.argmax()]), float(fr.max())
    theta = math.degrees(math.atan2(h_opt, r_opt))
    paper = a2g.PAPER_OPTIMAL_ELEVATION_DEG[name]
    assert theta == pytest.approx(paper, rel=0.02)
    assert h_opt == pytest.approx(r_opt * math.tan(math.radians(paper)), rel=0.02)
    assert a2g.optimal_elevation_deg(env) == pytest.approx(paper, abs=0.005)


def radio(**kw) -> RadioParams:
    base = dict(
        tx_power_w=0.1,
        attenuation_db=-38.46,
        path_loss_exponent=2.0,
        noise_w=1e-14,
        sinr_threshold_db=-2.5,
        max_devices=150,
        model="al_hourani",
        environment=URBAN,
    )
    base.update(kw)
    return RadioParams(**base)


def test_received_power_is_p_times_ten_to_the_minus_path_loss():
    g = np.array([[0.0, 0.0], [300.0, 0.0]])
    u = np.array([[0.0, 0.0, 300.0]])
    rx = received_power(g, u, radio())
    for i, r in enumerate((0.0, 300.0)):
        assert rx[i, 0] == pytest.approx(0.1 * 10 ** (-a2g.mean_path_loss_db(r, 300.0, URBAN, 2e9) / 10), rel=1e-12)
    # 300 m straight below: FSPL 38.4684 + 49.5424 = 88.0108 dB, P_LoS(90) = 1 - 2.5e-5: 1.0005 dB
    assert 10 * math.log10(rx[0, 0] / 0.1) == pytest.approx(-89.0113, abs=1e-4)
    assert 10 * math.log10(rx[1, 0] / 0.1) == pytest.approx(-92.6350, abs=1e-4)


def test_per_uav_power_and_bernoulli_draws():
    g = np.array([[0.0, 0.0]])
    u = np.array([[300.0, 0.0, 300.0], [300.0, 0.0, 300.0]])
    r = radio(uav_power_w=(0.1, 0.2), los="bernoulli")
    los_u = np.array([[0.5, 0.99]])  # P_LoS(45) = 0.9677: UAV 0 in LoS, UAV 1 not
    rx = received_power(g, u, r, los_u)
    fspl = a2g.fspl_db(math.hypot(300, 300), 2e9)
    assert rx[0, 0] == pytest.approx(0.1 * 10 ** (-(fspl + 1.0) / 10), rel=1e-12)
    assert rx[0, 1] == pytest.approx(0.2 * 10 ** (-(fspl + 20.0) / 10), rel=1e-12)
    # without draws the bernoulli radio falls back to the mean
    assert received_power(g, u, r)[0, 0] == pytest.approx(received_power(g, u, radio())[0, 0], rel=1e-12)


def test_altitude_trades_los_against_distance():
    """A device 400 m out sees a UAV at 300 m better than one at 100 m (LoS), one at 2000 m worse."""
    g = np.array([[400.0, 0.0]])
    rx = [received_power(g, np.array([[0.0, 0.0, h]]), radio())[0, 0] for h in (100.0, 300.0, 2000.0)]
    assert rx[1] > rx[0] and rx[1] > rx[2]


def test_association_takes_the_strongest_not_the_nearest():
    # UAV 0 at 260 m horizontal, 100 m up (slant 278.6 m, 21 deg); UAV 1 at 250 m, 200 m up
    # (slant 320.2 m, 38.7 deg). Free space: UAV 0. Urban: UAV 1 (higher LoS chance).
    g = np.array([[0.0, 0.0]])
    u = np.array([[260.0, 0.0, 100.0], [0.0, 250.0, 200.0]])
    free = radio(model="free_space", environment=None, sinr_threshold_db=-30.0)
    assert serve(g, u, free)[0].tolist() == [0]
    assert serve(g, u, radio(sinr_threshold_db=-30.0))[0].tolist() == [1]


def test_best_sinr_matches_the_full_matrix_in_any_block_size(monkeypatch):
    rng = np.random.default_rng(5)
    g = rng.random((3000, 2)) * 2000
    u = np.column_stack([rng.random((40, 2)) * 2000, rng.uniform(200, 400, 40)])
    r = radio()
    full = sinr(g, u, r)
    best, best_g = best_sinr(g, u, r)
    assert best.tolist() == full.argmax(axis=1).tolist()
    assert np.allclose(best_g, full.max(axis=1), rtol=1e-12)
    from uavbs_des.models import downlink

    monkeypatch.setattr(downlink, "BLOCK_PAIRS", 97)
    b2, g2 = best_sinr(g, u, r)
    assert b2.tolist() == best.tolist() and g2.tobytes() == best_g.tobytes()


def test_no_compiled_kernel_and_no_bounded_sum_for_the_air_to_ground_channel(monkeypatch):
    """Large enough for the compiled kernel and the auto bounded sum: the air-to-ground radio
    runs numpy's exact sum, the same bits with numba on or off; "bounded" is refused."""
    from uavbs_des.models import downlink, kernels

    rng = np.random.default_rng(6)
    g = rng.random((4000, 2)) * 4000
    u = np.column_stack([rng.random((70, 2)) * 4000, rng.uniform(200, 400, 70)])
    assert len(g) * len(u) >= downlink.KERNEL_PAIRS
    monkeypatch.setattr(downlink.bounded, "AUTO_PAIRS", 1)
    r = radio(interference="auto")
    on = best_sinr(g, u, r)
    kernels._best_sinr.cache_clear()
    monkeypatch.setenv("UAVBS_DES_NUMBA", "0")
    off = best_sinr(g, u, r)
    kernels._best_sinr.cache_clear()
    assert on[0].tobytes() == off[0].tobytes() and on[1].tobytes() == off[1].tobytes()
    full = sinr(g, u, r)
    assert on[0].tolist() == full.argmax(axis=1).tolist()
    with pytest.raises(ValueError, match="bounded"):
        best_sinr(g, u, radio(interference="bounded"))


def test_the_keys_and_their_checks():
    p = config.from_mapping({"channel": {"model": "al_hourani", "environment": "dense_urban"}}).params
    r = p.radio
    assert r.model == "al_hourani" and r.environment == a2g.ENVIRONMENTS["dense_urban"] and r.los == "mean"
    assert r.carrier_hz == 2e9 and not r.plain
    assert config.defaults().params.radio.plain  # the paper's radio by default
    for table, key in [
        ({"channel": {"environment": "suburban"}}, "channel.environment"),
        ({"channel": {"los": "bernoulli"}}, "channel.los"),
        ({"channel": {"model": "al_hourani", "path_loss_exponent": 3.0}}, "channel.path_loss_exponent"),
        ({"channel": {"model": "al_hourani", "interference": "bounded"}}, "channel.interference"),
        ({"channel": {"model": "rayleigh"}}, "channel.model"),
    ]:
        with pytest.raises(config.ScenarioError) as e:
            config.from_mapping(table)
        assert e.value.key == key
