"""Coefficient diagram method: indices, τ, standard forms, limits, solver."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _reference import approx
from twomass import cdm

# Manabe's standard 4th-order polynomial with τ = 1, written out by hand:
#   a_0 = 1, a_1 = τ, a_2 = τ^2/2.5, a_3 = τ^3/(2 * 2.5^2), a_4 = τ^4/(2 * 2^2 * 2.5^3)
MANABE4 = [1 / 125, 1 / 12.5, 1 / 2.5, 1.0, 1.0]


def test_stability_indices_manabe4():
    np.testing.assert_allclose(cdm.stability_indices(MANABE4), [2.5, 2.0, 2.0], rtol=1e-14)
    assert cdm.equivalent_time_constant(MANABE4) == approx(1.0, rel=1e-15)


def test_stability_indices_hand_polynomial():
    # s^4 + 2 s^3 + 3 s^2 + 4 s + 5: a_0 = 5, a_1 = 4, a_2 = 3, a_3 = 2, a_4 = 1
    g = cdm.stability_indices([1, 2, 3, 4, 5])
    np.testing.assert_allclose(g, [16 / 15, 9 / 8, 4 / 3], rtol=1e-15)
    assert cdm.equivalent_time_constant([1, 2, 3, 4, 5]) == approx(0.8, rel=1e-15)
    assert isinstance(cdm.equivalent_time_constant([1, 2, 3, 4, 5]), float)


def test_stability_indices_quadratic_and_linear():
    # J s^2 + Kp s + KI: γ_1 = Kp^2 / (J KI)
    assert cdm.stability_indices([2.0, 3.0, 0.5]) == approx([9.0 / 1.0], rel=1e-15)
    assert cdm.stability_indices([2.0, 3.0]).size == 0
    assert cdm.equivalent_time_constant([2.0, 3.0]) == approx(2.0 / 3.0, rel=1e-15)


def test_indices_are_scale_invariant():
    # γ_i are unchanged by p(s) -> c p(k s)
    p = np.array([0.3, 1.7, 2.9, 1.1, 0.4, 0.05])
    k, c = 3.7, 11.0
    n = len(p) - 1
    q = c * p * k ** (n - np.arange(n + 1))
    np.testing.assert_allclose(cdm.stability_indices(q), cdm.stability_indices(p), rtol=1e-13)
    assert cdm.equivalent_time_constant(q) == approx(k * cdm.equivalent_time_constant(p),
                                                            rel=1e-14)


def test_characteristic_polynomial_manabe4():
    np.testing.assert_allclose(cdm.characteristic_polynomial(1.0, (2.5, 2.0, 2.0)), MANABE4,
                               rtol=1e-14)
    tau, a0 = 3.0, 2.0
    expected = [a0 * tau ** 4 / 125, a0 * tau ** 3 / 12.5, a0 * tau ** 2 / 2.5, a0 * tau, a0]
    np.testing.assert_allclose(cdm.characteristic_polynomial(tau, [2.5, 2, 2], a0=a0), expected,
                               rtol=1e-14)


def test_characteristic_polynomial_general_formula():
    # a_i = a_0 τ^i / (γ_{i-1} γ_{i-2}^2 ... γ_1^{i-1})
    tau, g = 1.3, [1.7, 2.2, 3.1, 1.9]
    a = [1.0]
    for i in range(1, len(g) + 2):
        den = 1.0
        for j in range(1, i):
            den *= g[j - 1] ** (i - j)
        a.append(tau ** i / den)
    np.testing.assert_allclose(cdm.characteristic_polynomial(tau, g), a[::-1], rtol=1e-13)


@pytest.mark.parametrize("order", [2, 3, 4, 5, 6, 8])
def test_manabe_standard_form_is_stable(order):
    poly = cdm.characteristic_polynomial(1.0, cdm.manabe_indices(order))
    assert len(poly) == order + 1
    assert np.all(np.roots(poly).real < 0)


positive = st.floats(min_value=0.05, max_value=20.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None, database=None)
@given(tau=st.floats(min_value=1e-2, max_value=1e2), a0=st.floats(min_value=1e-3, max_value=1e3),
       g=st.lists(positive, min_size=1, max_size=6))
def test_characteristic_polynomial_inverts_stability_indices(tau, a0, g):
    p = cdm.characteristic_polynomial(tau, g, a0=a0)
    assert len(p) == len(g) + 2
    assert p[-1] == approx(a0, rel=1e-15)
    np.testing.assert_allclose(cdm.stability_indices(p), g, rtol=1e-10)
    assert cdm.equivalent_time_constant(p) == approx(tau, rel=1e-12)


@settings(max_examples=50, deadline=None, database=None)
@given(st.lists(st.floats(min_value=1e-2, max_value=1e2), min_size=3, max_size=8))
def test_stability_indices_inverts_characteristic_polynomial(coeffs):
    p = np.array(coeffs)
    back = cdm.characteristic_polynomial(cdm.equivalent_time_constant(p), cdm.stability_indices(p),
                                         a0=p[-1])
    np.testing.assert_allclose(back, p, rtol=1e-9)


@pytest.mark.parametrize("order, expected", [(2, (2.5,)), (3, (2.5, 2.0)), (4, (2.5, 2.0, 2.0)),
                                             (7, (2.5, 2.0, 2.0, 2.0, 2.0, 2.0))])
def test_manabe_indices(order, expected):
    assert cdm.manabe_indices(order) == expected
    assert cdm.manabe_indices(np.int64(order)) == expected


@pytest.mark.parametrize("bad", [1, 0, -4, 2.0, 3.5, True, "4", None, math.nan])
def test_manabe_indices_rejects(bad):
    with pytest.raises(ValueError, match="order"):
        cdm.manabe_indices(bad)


def test_stability_limits_by_hand():
    # γ_i* = 1/γ_{i+1} + 1/γ_{i-1} with 1/γ_0 = 1/γ_n = 0
    np.testing.assert_allclose(cdm.stability_limits([2.5, 2.0, 2.0]), [0.5, 0.9, 0.5], rtol=1e-15)
    np.testing.assert_allclose(cdm.stability_limits([4.0, 5.0]), [0.2, 0.25], rtol=1e-15)
    np.testing.assert_allclose(cdm.stability_limits([2.5, 2.0, 2.0, 2.0]), [0.5, 0.9, 1.0, 0.5],
                               rtol=1e-15)
    np.testing.assert_allclose(cdm.stability_limits([3.0]), [0.0], atol=0)


def test_standard_form_exceeds_its_limits():
    g = np.array(cdm.manabe_indices(6))
    assert np.all(g > 1.12 * cdm.stability_limits(g))


@pytest.mark.parametrize("bad", [[], [2.5, 0.0], [2.5, math.nan, 2.0], [[2.5, 2.0]]])
def test_stability_limits_rejects(bad):
    with pytest.raises(ValueError):
        cdm.stability_limits(bad)


@pytest.mark.parametrize("bad", [[1.0], [], [[1, 2], [3, 4]], [1, math.nan, 1], [1, math.inf, 1],
                                 [1, 0, 1], [0, 1, 1], [1, 1, 0], "abc", None])
def test_stability_indices_rejects(bad):
    with pytest.raises(ValueError):
        cdm.stability_indices(bad)


@pytest.mark.parametrize("bad", [[1.0], [1, 2, 0], [1, 2, math.nan], [[1, 2]], None])
def test_equivalent_time_constant_rejects(bad):
    with pytest.raises(ValueError):
        cdm.equivalent_time_constant(bad)


@pytest.mark.parametrize("tau", [0.0, -1.0, math.nan, math.inf])
def test_characteristic_polynomial_rejects_bad_tau(tau):
    with pytest.raises(ValueError, match="tau"):
        cdm.characteristic_polynomial(tau, [2.5, 2.0])


@pytest.mark.parametrize("tau", ["1", None, True])
def test_characteristic_polynomial_rejects_non_numeric_tau(tau):
    with pytest.raises(ValueError, match="tau"):
        cdm.characteristic_polynomial(tau, [2.5, 2.0])


@pytest.mark.parametrize("indices", [[], [2.5, 0.0], [2.5, -2.0], [2.5, math.nan], [math.inf],
                                     [[2.5, 2.0]]])
def test_characteristic_polynomial_rejects_bad_indices(indices):
    with pytest.raises(ValueError, match="indices"):
        cdm.characteristic_polynomial(1.0, indices)


@pytest.mark.parametrize("a0", [0.0, math.nan, math.inf])
def test_characteristic_polynomial_rejects_bad_a0(a0):
    with pytest.raises(ValueError, match="a0"):
        cdm.characteristic_polynomial(1.0, [2.5, 2.0], a0=a0)


def test_solve_indices_cubic_known_solution():
    # s^3 + x s^2 + y s + 1:  γ_1 = y^2 / x = 2.5,  γ_2 = x^2 / y = 2
    # => x^3 = 10, y = x^2 / 2
    x = cdm.solve_indices(lambda v: np.array([1.0, v[0], v[1], 1.0]), [1.0, 1.0], [2.5, 2.0])
    np.testing.assert_allclose(x, [10 ** (1 / 3), 10 ** (2 / 3) / 2], rtol=1e-10)


def test_solve_indices_paper_fast_design():
    # eq. (15) with unknowns (q, Kp, KI): solution eqs. (20)-(23)
    def coeffs(v):
        q, kp, ki = v
        return np.array([q, kp * (1 - q), 1 + ki * (1 - q), kp * (1 - q), ki * (1 - q)])

    x = cdm.solve_indices(coeffs, [0.5, 1.0, 0.5], [2.5, 2.0, 2.0])
    np.testing.assert_allclose(x, [5 / 16, 10 * math.sqrt(2) / 11, 4 / 11], rtol=1e-10)


def test_solve_indices_uses_first_m_targets():
    # one unknown, several targets: only γ_1 is matched.  x s^2 + 1 s + 1: γ_1 = 1 / x
    x = cdm.solve_indices(lambda v: np.array([v[0], 1.0, 1.0]), [1.0], [4.0, 99.0, 99.0])
    np.testing.assert_allclose(x, [0.25], rtol=1e-10)


def test_solve_indices_impossible():
    # x s^2 + x s + x has γ_1 = 1 whatever x is
    with pytest.raises(ValueError):
        cdm.solve_indices(lambda v: np.array([v[0], v[0], v[0]]), [1.0], [2.5])


def test_solve_indices_impossible_needs_negative_parameter():
    # s^2 + s + x: γ_1 = 1/x = -2 would need x < 0
    with pytest.raises(ValueError):
        cdm.solve_indices(lambda v: np.array([1.0, 1.0, v[0]]), [1.0], [-2.0])


@pytest.mark.parametrize("x0", [[0.0, 1.0], [-1.0, 1.0]])
def test_solve_indices_rejects_non_positive_start(x0):
    with pytest.raises(ValueError, match="x0"):
        cdm.solve_indices(lambda v: np.array([1.0, v[0], v[1], 1.0]), x0, [2.5, 2.0])


def test_coefficient_diagram_of_manabe_form_and_of_a_real_loop():
    import twomass as tm

    # Manabe's 4th-order standard form with τ = 3: a_i from γ's by hand (independent of cdm)
    tau, g1, g2, g3 = 3.0, 2.5, 2.0, 2.0
    a0 = 1.0
    a1 = tau * a0
    a2 = a1 ** 2 / (g1 * a0)
    a3 = a2 ** 2 / (g2 * a1)
    a4 = a3 ** 2 / (g3 * a2)
    d = tm.cdm.coefficient_diagram([a4, a3, a2, a1, a0])
    np.testing.assert_allclose(d.a, [a0, a1, a2, a3, a4], rtol=1e-14)
    np.testing.assert_allclose(d.gamma, [2.5, 2.0, 2.0], rtol=1e-14)
    np.testing.assert_allclose(d.gamma_star, [1 / 2.0, 1 / 2.5 + 1 / 2.0, 1 / 2.0], rtol=1e-14)
    assert d.tau == pytest.approx(3.0, rel=1e-14)
    assert list(d.order) == [0, 1, 2, 3, 4]
    assert np.all(d.margin > 1.12)
    # a real loop: coefficients are those of python-control's closed-loop denominator
    scen = tm.Scenario()
    loop = scen.loop()
    den = np.poly(loop.poles)
    dd = tm.cdm.coefficient_diagram(den)
    np.testing.assert_allclose(dd.a / dd.a[0], den[::-1] / den[-1], rtol=1e-9)


@pytest.mark.parametrize("coeffs, msg", [([1, -1, 1], "a_1"), ([1, 2, 0], "a_0"), ([1, 2], "degree 2")])
def test_coefficient_diagram_rejects_unstable_or_short(coeffs, msg):
    import twomass as tm

    with pytest.raises(ValueError, match=msg):
        tm.cdm.coefficient_diagram(coeffs)
