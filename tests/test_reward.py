"""The DQLSI reward, paper Eq. 8: R = coop + (e_{t-1} - e_t)/(e_t + e_{t-1}) + own."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uavbs_des.models.reward import dqlsi_reward


def r(score, prev_score, local, prev_local, e, prev_e):
    return dqlsi_reward(
        score=score,
        prev_score=prev_score,
        local_total=local,
        prev_local_total=prev_local,
        energy_j=e,
        prev_energy_j=prev_e,
    )


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        # own +1 (score up), coop +1 (C^o up), equal energies -> 0
        ((10, 8, 30, 25, 100.0, 100.0), 1 + 0 + 1),
        # own 0 (equal), coop -1 (C^o equal is not a rise), energy (3 - 1)/(1 + 3) = 0.5
        ((10, 10, 30, 30, 1.0, 3.0), -1 + 0.5 + 0),
        # own -1, coop -1 (C^o fell), energy (0 - 2)/(2 + 0) = -1
        ((7, 10, 20, 30, 2.0, 0.0), -1 - 1 - 1),
        # own -1 but C^o rose thanks to neighbours: +1; energy (150 - 126)/(126 + 150)
        ((7, 10, 40, 30, 126.0, 150.0), 1 + 24 / 276 - 1),
        # own +1 while C^o fell (neighbours lost more); energy (100 - 300)/400 = -0.5
        ((12, 10, 25, 30, 300.0, 100.0), -1 - 0.5 + 1),
        # both energies 0 -> energy term 0 (no 0/0)
        ((5, 5, 5, 4, 0.0, 0.0), 1 + 0 + 0),
        # fractional C^o (stale averages are allowed): a tiny rise counts
        ((5, 5, 30.25, 30.0, 10.0, 10.0), 1 + 0 + 0),
    ],
)
def test_hand_cases(args, expected):
    assert r(*args) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 400),
    st.integers(0, 400),
    st.floats(0, 1600),
    st.floats(0, 1600),
    st.floats(0, 1e5),
    st.floats(0, 1e5),
)
def test_reward_structure(score, prev, local, prev_local, e, prev_e):
    value = r(score, prev, local, prev_local, e, prev_e)
    own = (score > prev) - (score < prev)
    coop = 1 if local > prev_local else -1
    energy = value - own - coop
    assert -1 - 1e-12 <= energy <= 1 + 1e-12
    if e + prev_e > 0:
        assert energy == pytest.approx((prev_e - e) / (e + prev_e), abs=1e-9)
    else:
        assert energy == 0.0
