"""The bounded interference's two implementations (uavbs_des.models.bounded): numpy's and the
compiled kernel's (the fast extra) give the same bits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import requires
from test_bounded import RADIO, forced_plan, layout

from uavbs_des.models import bounded, kernels
from uavbs_des.models.downlink import best_sinr


@requires("numba")
@pytest.mark.parametrize(
    ("seed", "n", "m", "side", "radius", "b"),
    [(1, 20, 3000, 3000.0, 400.0, 2), (3, 200, 100000, 15811.0, 1500.0, 8), (9, 60, 300, 6000.0, 300.0, 1)],
)
def test_numpy_and_the_kernel_give_the_same_bits(seed, n, m, side, radius, b, monkeypatch):
    """The same nearest UAVs, SINRs and exactly-summed devices, bit for bit, at alpha = 2: on
    blocks of many devices, of one device (numpy would sum a single column pairwise) and with
    the threshold at the median SINR, where many devices are summed exactly."""
    if kernels.bounded_kernel() is None:
        pytest.skip("UAVBS_DES_NUMBA=0 turns the compiled kernel off")
    g, u = layout(seed, n, m, side)
    plan = forced_plan(g, radius, b)
    _, ge = best_sinr(g, u, RADIO)
    for radio in (RADIO, replace(RADIO, sinr_threshold_db=10 * np.log10(np.median(ge)))):
        kernel = bounded.best_sinr_bounded(g, u, radio, plan)
        monkeypatch.setattr(bounded.kernels, "bounded_kernel", lambda: None)
        plain = bounded.best_sinr_bounded(g, u, radio, plan)
        monkeypatch.undo()
        assert np.array_equal(kernel[0], plain[0])
        assert kernel[1].tobytes() == plain[1].tobytes()
        assert kernel[2] == plain[2]
    assert kernel[2] > 0  # the median threshold: some devices were summed exactly


def test_the_sequential_sum_adds_row_after_row():
    """numpy's reduction over the first axis adds rows in order for two columns or more; one
    column it sums pairwise (as a 1-D array), so _sequential_sum pads it."""
    rng = np.random.default_rng(0)
    for k, c in [(100, 1), (9, 1), (37, 2), (1000, 81), (3, 7)]:
        terms = rng.uniform(0, 1, (k, c)) ** 3
        want = terms[0].copy()
        for row in terms[1:]:
            want += row
        assert bounded._sequential_sum(terms).tobytes() == want.tobytes()
