"""Validation of the parameter dataclasses: bad input names the field and the allowed range."""

import math

import paper_values as P
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drill_env.params import (
    TABLE2_FRICTION,
    BitRockLaw,
    Controller,
    DrillString,
    Scenario,
    friction_eq6,
)

bad_positive = st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@pytest.mark.parametrize("name", ["density", "shear_modulus", "length", "radius_outer", "inertia_table",
                                  "inertia_bha"])
@given(value=bad_positive)
def test_string_rejects_non_positive_or_non_finite(name, value):
    with pytest.raises(ValueError, match=name):
        DrillString(**{name: value})


@given(ri=st.floats(min_value=0.0635, max_value=10.0))
def test_inner_radius_must_be_below_outer(ri):
    with pytest.raises(ValueError, match="radius_inner"):
        DrillString(radius_inner=ri)


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_n_elements_must_be_a_positive_integer(n):
    with pytest.raises(ValueError, match="n_elements"):
        DrillString(n_elements=n)


@given(w=st.one_of(st.floats(max_value=59.999), st.floats(min_value=200.001), st.just(math.nan)))
def test_wob_outside_the_eq6_fit_is_rejected(w):
    with pytest.raises(ValueError, match="wob_kn"):
        Scenario(wob_kn=w)


def test_error_message_names_value_and_range():
    with pytest.raises(ValueError, match=r"wob_kn = 250.0 kN is out of range; allowed: \[60, 200\] kN"):
        Scenario(wob_kn=250.0)


@given(kp=st.floats(max_value=-1e-9), ki=st.floats(min_value=0, max_value=1e3))
def test_negative_gains_are_rejected(kp, ki):
    with pytest.raises(ValueError, match="kp"):
        Controller(kp=kp, ki=ki)


def test_controller_torque_limits_and_units():
    with pytest.raises(ValueError, match="torque_min"):
        Controller(torque_min=5.0, torque_max=1.0)
    c = Controller(kw_kns=1.4)
    assert c.kw == pytest.approx(1400.0) and c.dynamic_wob


@given(st.floats(min_value=60, max_value=200))
def test_eq6_is_positive_over_its_fitted_range(w):
    a1, a2, beta = friction_eq6(w)
    assert a1 > 0 and a2 > 0 and 0 < beta < 0.1
    # velocity weakening (a2 > a1, the source of stick-slip) holds only above ~66.1 kN: at the bottom of
    # the fitted range eq. (6) gives a1 > a2
    assert (a2 > a1) == (w > 7.288 / 0.1103)


def test_table2_is_the_papers_table():
    assert TABLE2_FRICTION == P.TABLE2
    assert sorted(TABLE2_FRICTION) == [80.0, 100.0, 120.0, 140.0, 160.0]


@pytest.mark.parametrize(
    "wob_kn, a1, a2, beta",
    [
        # worked by hand from eq. (6): a1 = 0.0119 + 2.034/W, a2 = 0.1222 - 5.254/W, beta = 0.1 - 0.007 (W/100)^-4.3
        (100.0, 0.03224, 0.06966, 0.093),  # 0.0119 + 0.02034; 0.1222 - 0.05254; (1)^-4.3 = 1
        (200.0, 0.02207, 0.09593, 0.0996446),  # 2^-4.3 = 0.0625 * 0.812252 = 0.0507658
        (60.0, 0.0458, 0.0346333, 0.0370425),  # 0.6^-4.3 = e^(4.3 * 0.510826) = 8.99393
        (120.0, 0.02885, 0.0784167, 0.0968039),  # 1.2^-4.3 = e^(-4.3 * 0.182322) = 0.456584
    ],
)
def test_eq6_hand_values(wob_kn, a1, a2, beta):
    f1, f2, fb = friction_eq6(wob_kn)
    assert f1 == pytest.approx(a1, rel=1e-5) and f2 == pytest.approx(a2, rel=1e-5)
    assert fb == pytest.approx(beta, rel=1e-5)


@given(st.floats(min_value=60, max_value=200))
def test_eq6_is_the_printed_formula(w):
    assert friction_eq6(w) == pytest.approx(P.eq6(w), rel=1e-13)


@pytest.mark.parametrize("wob_kn", [80.0, 100.0, 120.0, 140.0, 160.0, 110.0])
@pytest.mark.parametrize("dynamic", [False, True])
def test_auto_law_picks_table2_or_eq6_as_the_paper_does(wob_kn, dynamic):
    """Table 2 for a constant WOB in its columns, eq. (6) whenever the WOB varies or is between columns."""
    law = BitRockLaw()
    expected = P.TABLE2[wob_kn] if (wob_kn in P.TABLE2 and not dynamic) else P.eq6(wob_kn)
    assert law.coefficients(wob_kn, dynamic) == pytest.approx(expected, rel=1e-13)
    scaled = BitRockLaw(scale_a1=1.1, scale_a2=0.9, scale_beta=1.2).coefficients(wob_kn, dynamic)
    assert scaled == pytest.approx((1.1 * expected[0], 0.9 * expected[1], 1.2 * expected[2]), rel=1e-13)


def test_eq6_approximates_table2():
    for w, (a1, a2, beta) in TABLE2_FRICTION.items():
        f1, f2, fb = friction_eq6(w)
        assert abs(f1 - a1) < 0.0015 and abs(f2 - a2) < 0.0015 and abs(fb - beta) < 0.0015


def test_law_validation():
    with pytest.raises(ValueError, match="source"):
        BitRockLaw(source="magic")
    with pytest.raises(ValueError, match="stick_threshold"):
        BitRockLaw(stick_threshold=0.0)
    with pytest.raises(ValueError, match="scale_a2"):
        BitRockLaw(scale_a2=-1.0)
