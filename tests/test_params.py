"""Validation of the parameter dataclasses: bad input names the field and the allowed range."""

import math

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
