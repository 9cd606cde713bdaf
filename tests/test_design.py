"""Designs against the paper's printed values and against loops closed with python-control."""
import math
import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import _reference as ref
from _reference import approx
from twomass import (DisturbanceObserver, FastDesign, PIDesign, SlowDesign, TwoMassPlant,
                     design_fast, design_pi, design_slow)
from twomass.design import slow_constants

SQ2, SQ5 = math.sqrt(2.0), math.sqrt(5.0)
R0S = [0.2, 1.0, 2.0, 5.0]          # the paper's four simulated inertia ratios

# ---------------------------------------------------------------- paper values, fast


def paper_fast_polynomial(q, Kp, KI):
    """Eq. (15), typed in from the paper."""
    return np.array([q, Kp * (1 - q), 1 + KI * (1 - q), Kp * (1 - q), KI * (1 - q)])


@pytest.mark.parametrize("R0", R0S)
def test_fast_normalized_values_eqs_20_to_23(R0):
    d = design_fast(TwoMassPlant.normalized(R0))
    assert isinstance(d, FastDesign)
    assert d.q == approx(5 / 16, rel=1e-13)
    assert d.H == approx(0.8 * SQ5, rel=1e-13)
    assert d.R == approx(11 / 5, rel=1e-13)
    assert d.tau_n == approx(5 * SQ2 / 2, rel=1e-13)
    assert d.Kp_n == approx(10 * SQ2 / 11, rel=1e-13)
    assert d.KI_n == approx(4 / 11, rel=1e-13)
    assert d.indices == (2.5, 2.0, 2.0)
    np.testing.assert_allclose(d.gamma, [2.5, 2.0, 2.0], rtol=1e-13)
    # J_M : J_L = 5 : 11 for the virtual motor inertia (eq. 20)
    assert (d.plant.J_M / d.K) / d.plant.J_L == approx(5 / 11, rel=1e-13)


@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("J, Ks", [(1.0, 1.0), (3.0, 250.0), (1e-3, 1e3)])
def test_fast_real_units_eqs_9_24_to_26(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_fast(P)
    J_L = J * R0 / (1 + R0)
    wa = math.sqrt(Ks / J_L)
    H = 0.8 * SQ5
    assert d.K == approx((H ** 2 - 1) / R0, rel=1e-13)          # eq. (9)
    assert d.K == approx(11 / (5 * R0), rel=1e-13)
    assert d.tau == approx(5 * SQ2 / 2 / wa, rel=1e-13)        # eq. (24)
    assert d.Kp == approx(10 * SQ2 / 11 * J_L * wa, rel=1e-13)  # eq. (25)
    assert d.KI == approx(4 / 11 * J_L * wa ** 2, rel=1e-13)    # eq. (26)
    # the nominal poles are those of eq. (15) scaled by ω_a
    poly = paper_fast_polynomial(5 / 16, 10 * SQ2 / 11, 4 / 11)
    assert ref.match_roots(d.poles, np.roots(poly) * wa, 1e-10)
    assert np.all(d.poles.real < 0)
    np.testing.assert_allclose(d.characteristic_polynomial(),
                               np.real(np.poly(np.roots(poly) * wa)), rtol=1e-9)
    assert d.plant is P


def test_fast_observer():
    P = TwoMassPlant.normalized(2.0, 4.0, 9.0)
    d = design_fast(P)
    ob = d.observer()
    assert isinstance(ob, DisturbanceObserver)
    assert ob.input_gain == approx(11 / 10, rel=1e-13)
    assert ob.feedback_gain == approx(1 - 11 / 10, rel=1e-13)
    assert ob.J_n == approx(4.0 / 3.0, rel=1e-14)
    assert math.isinf(ob.omega_o) and ob.ideal
    assert d.observer(123.0).omega_o == 123.0


@pytest.mark.parametrize("g", [(2.5, 2.0, 2.0), (3.0, 2.5, 2.0), (2.0, 1.5, 3.0), (4.0, 2.0, 2.5)])
def test_fast_any_indices_meet_their_targets(g):
    d = design_fast(TwoMassPlant.normalized(1.5), indices=g)
    poly = paper_fast_polynomial(d.q, d.Kp_n, d.KI_n)
    np.testing.assert_allclose(ref.indices(poly), g, rtol=1e-12)
    assert d.tau_n == approx(poly[3] / poly[4], rel=1e-13)        # eq. (16)
    assert d.H == approx(1 / math.sqrt(d.q), rel=1e-13)            # eq. (11)
    assert d.R == approx(1 / d.q - 1, rel=1e-13)                   # eq. (13)


@pytest.mark.parametrize("g", [(2.5, 2.0, 2.0), (3.0, 2.5, 2.0), (2.0, 1.5, 3.0)])
def test_fast_closed_equals_numeric(g):
    P = TwoMassPlant.normalized(0.7, 2.0, 30.0)
    a, b = design_fast(P, indices=g), design_fast(P, indices=g, method="numeric")
    for name in ("q", "Kp_n", "KI_n", "tau_n", "K", "H", "R", "Kp", "KI", "tau"):
        assert getattr(b, name) == approx(getattr(a, name), rel=1e-10), name


@pytest.mark.parametrize("kwargs", [{"indices": (0.5, 1.0, 2.0)}, {"indices": (2.5, 2.0)},
                                    {"indices": (2.5, 2.0, -2.0)}, {"indices": (2.5, math.nan, 2.0)},
                                    {"method": "bogus"}, {"indices": (1.2, 1.0, 0.5)}])
def test_fast_rejects(kwargs):
    with pytest.raises(ValueError):
        design_fast(TwoMassPlant.normalized(1.0), **kwargs)


# ---------------------------------------------------------------- paper values, slow

def paper_omega_o():
    """Real root of eq. (39) with the printed constants."""
    tau, A, B = ref.paper_slow_constants()
    roots = np.roots([B, -A, tau, -1.0])
    real = [z.real for z in roots if abs(z.imag) < 1e-9]
    assert len(real) == 1
    return real[0]


def test_paper_slow_constants_printed_values():
    tau, A, B = ref.paper_slow_constants()
    assert tau == approx(6.882, abs=5e-4)
    assert A == approx(17.944, abs=5e-4)
    assert B == approx(19.193, abs=5e-4)
    w = paper_omega_o()
    assert w == approx(0.3249, abs=5e-5)
    Kp = A / B - w
    assert Kp == approx(0.6100, abs=5e-5)
    assert 1 / (B * Kp * w) == approx(0.2629, abs=5e-5)
    # eq. (37): 0.6434, not the printed 0.6973
    assert A ** 2 / (B * (tau + B)) == approx(0.6434, abs=5e-5)
    # the p giving γ_4 = 2 is 2B(τ+B)/A^2 = 3.108; the paper's "~2.8" (= 2/0.6973)
    # carries the same misprint as eq. (37)
    assert 2 * B * (tau + B) / A ** 2 == approx(3.1, abs=0.05)


def test_slow_constants_match_eqs_36_40_41():
    tau, A, B = slow_constants()
    ptau, pA, pB = ref.paper_slow_constants()
    assert tau == approx(ptau, rel=1e-12)
    assert A == approx(pA, rel=1e-12)
    assert B == approx(pB, rel=1e-12)
    assert A == approx(9 + 4 * SQ5, rel=1e-12)
    assert tau ** 4 - 50 * tau ** 2 + 125 == approx(0.0, abs=1e-9)
    assert slow_constants((2.5, 2.0, 2.0)) == approx((tau, A, B), rel=1e-15)


@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("J, Ks", [(1.0, 1.0), (3.0, 250.0), (1e-3, 1e3)])
def test_slow_paper_values_at_r_equal_p(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_slow(P)
    assert isinstance(d, SlowDesign)
    tau, A, B = ref.paper_slow_constants()
    w = paper_omega_o()
    Kp = A / B - w                        # eq. (42)
    wc = 1 / (B * Kp * w)                 # eq. (43)
    p = 1 + R0
    assert d.p == approx(p, rel=1e-14)
    assert d.r == approx(p, rel=1e-14)                       # eq. (38)
    assert d.r * P.J_M == approx(J, rel=1e-13)               # r J_M0 = J_M0 + J_L
    assert d.tau_n == approx(tau, rel=1e-10)                 # eq. (36)
    assert d.omega_o_n == approx(w, rel=1e-10)
    assert d.Kp_n == approx(Kp, rel=1e-10)
    assert d.omega_c_n == approx(wc, rel=1e-10)
    np.testing.assert_allclose(d.gamma[:3], [2.5, 2.0, 2.0], rtol=1e-10)
    assert d.gamma[3] / p == approx(A ** 2 / (B * (tau + B)), rel=1e-10)   # eq. (37)
    wa = math.sqrt(Ks / (J * R0 / (1 + R0)))
    assert d.omega_o == approx(w * wa, rel=1e-10)
    assert d.omega_c == approx(wc * wa, rel=1e-10)
    assert d.Kp == approx(Kp * J * wa, rel=1e-10)
    assert d.KI == approx(Kp * J * wa * wc * wa, rel=1e-10)
    assert d.tau == approx(tau / wa, rel=1e-10)
    assert len(d.poles) == 5 and np.all(d.poles.real < 0)


def test_slow_omega_a_of_p():
    # "ω_a = (p/(p-1))^(1/2)" in the paper's units J_M0 + J_L = 1, K_s = 1
    for R0 in R0S:
        p = 1 + R0
        assert TwoMassPlant.normalized(R0).omega_a == approx(math.sqrt(p / (p - 1)), rel=1e-14)


def test_slow_observer():
    P = TwoMassPlant.normalized(3.0, 2.0, 5.0)
    d = design_slow(P, r=2.5)
    ob = d.observer()
    assert (ob.input_gain, ob.feedback_gain) == (1.0, 1.0)
    assert ob.J_n == approx(2.5 * 0.5, rel=1e-14)
    assert ob.omega_o == approx(d.omega_o, rel=1e-15)


@pytest.mark.parametrize("rho", [1.0, 0.5, 2.0])
@pytest.mark.parametrize("R0", [0.2, 1.0, 5.0])
def test_slow_closed_equals_numeric(R0, rho):
    P = TwoMassPlant.normalized(R0, 2.0, 30.0)
    r = rho * (1 + R0)
    a, b = design_slow(P, r=r), design_slow(P, r=r, method="numeric")
    for name in ("omega_o_n", "omega_c_n", "Kp_n", "tau_n", "omega_o", "omega_c", "Kp", "KI", "tau"):
        assert getattr(b, name) == approx(getattr(a, name), rel=1e-10), name
    np.testing.assert_allclose(b.gamma, a.gamma, rtol=1e-10)


@pytest.mark.parametrize("rho", [0.25, 0.5, 0.75, 1.5, 2.0, 4.0, 6.0])
def test_slow_other_r_solves_the_cubic(rho):
    # generalized eq. (39): ρ B ω^3 - A ω^2 + τ ω - 1 = 0, Kp = A/B - ρ ω, ω_c = 1/(B Kp ω)
    R0 = 1.5
    d = design_slow(TwoMassPlant.normalized(R0), r=rho * (1 + R0))
    tau, A, B = ref.paper_slow_constants()
    w = d.omega_o_n
    assert rho * B * w ** 3 - A * w ** 2 + tau * w - 1 == approx(0.0, abs=1e-10)
    assert d.Kp_n == approx(A / B - rho * w, rel=1e-10)
    assert d.omega_c_n == approx(1 / (B * d.Kp_n * w), rel=1e-10)
    np.testing.assert_allclose(d.gamma[:3], [2.5, 2.0, 2.0], rtol=1e-10)
    assert d.gamma[3] / (1 + R0) == approx(A ** 2 / (B * (tau + B)), rel=1e-10)
    assert d.tau_n == approx(tau, rel=1e-10)


@pytest.mark.parametrize("method", ["closed", "numeric"])
@pytest.mark.parametrize("rho", [10.0, 50.0])
def test_slow_r_too_large(method, rho):
    P = TwoMassPlant.normalized(1.0)
    with pytest.raises(ValueError):
        design_slow(P, r=rho * 2.0, method=method)


@pytest.mark.parametrize("r", [0.0, -1.0, math.nan, math.inf, "2", True])
def test_slow_bad_r_named(r):
    with pytest.raises(ValueError, match=r"\br\b"):
        design_slow(TwoMassPlant.normalized(1.0), r=r)


@pytest.mark.parametrize("kwargs", [{"method": "bogus"}, {"indices": (2.5, 2.0)},
                                    {"indices": (2.5, 0.0, 2.0)}])
def test_slow_rejects(kwargs):
    with pytest.raises(ValueError):
        design_slow(TwoMassPlant.normalized(1.0), **kwargs)


# ---------------------------------------------------------------- plain PI

@pytest.mark.parametrize("R0, J, Ks", [(1.0, 1.0, 1.0), (0.2, 5.0, 40.0), (5.0, 1e-2, 1e2)])
def test_design_pi(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_pi(P)
    assert isinstance(d, PIDesign)
    tau = design_fast(P).tau
    assert d.tau == approx(tau, rel=1e-13)
    assert d.Kp == approx(2.5 * J / tau, rel=1e-13)
    assert d.KI == approx(d.Kp / tau, rel=1e-13)
    np.testing.assert_allclose(d.gamma, [2.5], rtol=1e-13)
    assert ref.match_roots(d.poles, np.roots([J, d.Kp, d.KI]), 1e-12)
    ob = d.observer()
    assert (ob.input_gain, ob.feedback_gain) == (1.0, 0.0)


def test_design_pi_custom():
    P = TwoMassPlant.normalized(1.0, 2.0, 8.0)
    d = design_pi(P, tau=0.5, indices=[3.0])
    assert d.Kp == approx(3.0 * 2.0 / 0.5, rel=1e-14)
    assert d.KI == approx(12.0 / 0.5, rel=1e-14)
    np.testing.assert_allclose(d.gamma, [3.0], rtol=1e-13)


@pytest.mark.parametrize("kwargs", [{"tau": 0.0}, {"tau": -1.0}, {"tau": math.nan},
                                    {"tau": math.inf}, {"tau": "1"}])
def test_design_pi_bad_tau(kwargs):
    with pytest.raises(ValueError, match="tau"):
        design_pi(TwoMassPlant.normalized(1.0), **kwargs)


def test_design_pi_bad_indices():
    with pytest.raises(ValueError):
        design_pi(TwoMassPlant.normalized(1.0), indices=[2.5, 2.0])


# ---------------------------------------------------------------- closed loops from python-control

log_uniform = st.floats(min_value=math.log(0.05), max_value=math.log(20.0)).map(math.exp)
log_scale = st.floats(min_value=math.log(1e-3), max_value=math.log(1e3)).map(math.exp)


def closed_char_poly(blocks):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys = control.interconnect(blocks, inputs=["w_ref", "T_L"], outputs=["w_M", "w_L"])
    return ref.char_poly(sys), sys


@settings(max_examples=50, deadline=None, database=None)
@given(R0=log_uniform, J=log_scale, Ks=log_scale)
def test_fast_design_closed_loop_is_manabe(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_fast(P)
    # ideal fast observer = virtual motor inertia J_M0 / K (eq. 6), T_M = u
    virtual = TwoMassPlant(P.J_M / d.K, P.J_L, P.K_s)
    poly, sys = closed_char_poly(ref.blocks(virtual, 1.0, 0.0, None, None, d.Kp, d.KI))
    assert len(poly) == 5
    np.testing.assert_allclose(ref.indices(poly), [2.5, 2.0, 2.0], rtol=1e-8)
    assert poly[-2] / poly[-1] == approx(d.tau, rel=1e-8)
    assert np.all(np.linalg.eigvals(sys.A).real < 0)


@settings(max_examples=50, deadline=None, database=None)
@given(R0=log_uniform, J=log_scale, Ks=log_scale)
def test_slow_design_closed_loop_is_manabe(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_slow(P)
    poly, sys = closed_char_poly(ref.blocks(P, 1.0, 1.0, d.r * P.J_M, d.omega_o, d.Kp, d.KI))
    assert len(poly) == 6
    g = ref.indices(poly)
    np.testing.assert_allclose(g[:3], [2.5, 2.0, 2.0], rtol=1e-8)
    tau, A, B = ref.paper_slow_constants()
    assert g[3] / (1 + R0) == approx(A ** 2 / (B * (tau + B)), rel=1e-8)   # eq. (37)
    assert poly[-2] / poly[-1] == approx(d.tau, rel=1e-8)
    assert d.tau * P.omega_a == approx(tau, rel=1e-10)


@settings(max_examples=30, deadline=None, database=None)
@given(R0=log_uniform, J=log_scale, Ks=log_scale,
       rho=st.floats(min_value=math.log(0.3), max_value=math.log(6.0)).map(math.exp))
def test_slow_gamma4_independent_of_r(R0, J, Ks, rho):
    """Eq. (37): γ_4 / p and τ do not depend on r."""
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_slow(P, r=rho * (1 + R0))
    poly, _ = closed_char_poly(ref.blocks(P, 1.0, 1.0, d.r * P.J_M, d.omega_o, d.Kp, d.KI))
    g = ref.indices(poly)
    tau, A, B = ref.paper_slow_constants()
    np.testing.assert_allclose(g[:3], [2.5, 2.0, 2.0], rtol=1e-7)
    assert g[3] / (1 + R0) == approx(A ** 2 / (B * (tau + B)), rel=1e-7)
    assert poly[-2] / poly[-1] * P.omega_a == approx(tau, rel=1e-7)
