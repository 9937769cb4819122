"""The Student-t interval every results table uses (uavbs_des.models.statistics), against
numbers worked out by hand from a t table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import needs

from uavbs_des.models.statistics import mde, t_interval

needs("scipy")

#: Student's t quantiles from a printed table: t_{0.975, 3}, t_{0.975, 9}, t_{0.80, 9}.
T975_3, T975_9, T80_9 = 3.182446, 2.262157, 0.883404


def test_the_interval_of_four_values_by_hand():
    # mean 2.5; s = sqrt(((1.5^2 + 0.5^2) * 2) / 3) = sqrt(5 / 3); half = t s / sqrt(4)
    mean, half, n = t_interval([1.0, 2.0, 3.0, 4.0])
    assert (mean, n) == (2.5, 4)
    assert half == pytest.approx(T975_3 * math.sqrt(5 / 3) / 2, rel=1e-6)


def test_non_finite_values_are_left_out_and_short_samples_have_no_half_width():
    assert t_interval(np.array([2.0, math.nan, math.inf]))[::2] == (2.0, 1)
    assert math.isnan(t_interval([2.0])[1])
    mean, half, n = t_interval({}.values())  # any iterable, none finite
    assert math.isnan(mean) and math.isnan(half) and n == 0
    assert t_interval(iter([1.0, 2.0, 3.0, 4.0])) == t_interval(np.array([1.0, 2.0, 3.0, 4.0]))


def test_the_minimum_detectable_effect_by_hand():
    assert mde(1.0, 10) == pytest.approx((T975_9 + T80_9) / math.sqrt(10), rel=1e-5)
    assert math.isnan(mde(1.0, 1)) and math.isnan(mde(math.nan, 10))
