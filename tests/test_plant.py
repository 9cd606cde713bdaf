"""TwoMassPlant: validation, normalization, eqs. (3)-(5), model errors, T_M -> ω_M."""
import math

import control
import numpy as np
import pytest

import _reference as ref
from _reference import approx
from twomass import TwoMassPlant

BAD_VALUES = [-1.0, 0.0, -0.0, math.nan, math.inf, -math.inf, True, False, "1.0", None, 1j]
FIELDS = ["J_M", "J_L", "K_s"]


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("bad", BAD_VALUES, ids=repr)
def test_bad_parameter_rejected_with_its_name(field, bad):
    kwargs = {"J_M": 0.4, "J_L": 0.6, "K_s": 2.0}
    kwargs[field] = bad
    with pytest.raises(ValueError, match=field):
        TwoMassPlant(**kwargs)


@pytest.mark.parametrize("field", FIELDS)
def test_other_fields_not_blamed(field):
    kwargs = {"J_M": 0.4, "J_L": 0.6, "K_s": 2.0}
    kwargs[field] = -3.0
    with pytest.raises(ValueError) as info:
        TwoMassPlant(**kwargs)
    for other in FIELDS:
        if other != field:
            assert other not in str(info.value)


def test_valid_values_stored_as_float():
    P = TwoMassPlant(1, 2, 3)        # ints are fine
    assert (P.J_M, P.J_L, P.K_s) == (1.0, 2.0, 3.0)
    assert all(type(v) is float for v in (P.J_M, P.J_L, P.K_s))
    P = TwoMassPlant(np.float64(0.25), np.int64(3), 1e-9)
    assert (P.J_M, P.J_L, P.K_s) == (0.25, 3.0, 1e-9)


def test_frozen():
    P = TwoMassPlant(1.0, 1.0, 1.0)
    with pytest.raises(AttributeError):
        P.J_M = 2.0


@pytest.mark.parametrize("R0, J, K", [(1.0, 1.0, 1.0), (0.2, 1.0, 1.0), (5.0, 2.0, 300.0),
                                      (2.2, 1e-3, 1e3), (0.05, 17.0, 0.5)])
def test_normalized(R0, J, K):
    P = TwoMassPlant.normalized(R0, J, K)
    # J_M + J_L = J (eq. 1), J_L / J_M = R0, K_s = K (eq. 2)
    assert P.J_M == approx(J / (1.0 + R0), rel=1e-14)
    assert P.J_L == approx(J * R0 / (1.0 + R0), rel=1e-14)
    assert P.J_M + P.J_L == approx(J, rel=1e-14)
    assert P.J_L / P.J_M == approx(R0, rel=1e-13)
    assert P.K_s == K
    assert P.J_total == approx(J, rel=1e-14)
    assert P.inertia_ratio == approx(R0, rel=1e-13)


@pytest.mark.parametrize("R0", [1e-4, 1e-6, 1e-9])
def test_normalized_small_inertia_ratio_keeps_precision(R0):
    # J_L = J R0 / (1 + R0) is representable to full precision; the ratio must survive
    P = TwoMassPlant.normalized(R0)
    assert P.J_L == approx(R0 / (1.0 + R0), rel=1e-12)
    assert P.inertia_ratio == approx(R0, rel=1e-12)


def test_normalized_defaults_are_paper_units():
    P = TwoMassPlant.normalized(3.0)
    assert (P.J_M, P.J_L, P.K_s) == (0.25, 0.75, 1.0)


@pytest.mark.parametrize("field, kwargs", [
    ("inertia_ratio", {"inertia_ratio": 0.0}),
    ("inertia_ratio", {"inertia_ratio": -2.0}),
    ("inertia_ratio", {"inertia_ratio": math.nan}),
    ("inertia_ratio", {"inertia_ratio": math.inf}),
    ("inertia_ratio", {"inertia_ratio": "2"}),
    ("inertia_ratio", {"inertia_ratio": True}),
    ("J_total", {"inertia_ratio": 1.0, "J_total": 0.0}),
    ("J_total", {"inertia_ratio": 1.0, "J_total": -1.0}),
    ("J_total", {"inertia_ratio": 1.0, "J_total": math.inf}),
    ("J_total", {"inertia_ratio": 1.0, "J_total": math.nan}),
    ("K_s", {"inertia_ratio": 1.0, "K_s": 0.0}),
    ("K_s", {"inertia_ratio": 1.0, "K_s": -5.0}),
    ("K_s", {"inertia_ratio": 1.0, "K_s": math.nan}),
    ("K_s", {"inertia_ratio": 1.0, "K_s": math.inf}),
])
def test_normalized_rejects_bad_input(field, kwargs):
    with pytest.raises(ValueError, match=field):
        TwoMassPlant.normalized(**kwargs)


@pytest.mark.parametrize("J_M, J_L, K_s", [(0.5, 0.5, 1.0), (1 / 6, 5 / 6, 1.0), (2.0, 0.3, 40.0),
                                           (1e-3, 2e-3, 1e3)])
def test_frequencies_against_hand_formulas(J_M, J_L, K_s):
    P = TwoMassPlant(J_M, J_L, K_s)
    omega_a = math.sqrt(K_s / J_L)                                # eq. (4)
    omega_r = math.sqrt(K_s * (J_M + J_L) / (J_M * J_L))          # eq. (3)
    assert P.omega_a == approx(omega_a, rel=1e-14)
    assert P.omega_r == approx(omega_r, rel=1e-14)
    H0 = math.sqrt(1.0 + J_L / J_M)                               # eq. (5)
    assert P.resonance_ratio == approx(H0, rel=1e-14)
    assert P.resonance_ratio == approx(P.omega_r / P.omega_a, rel=1e-13)


def test_frequencies_paper_example():
    # J_M0 = J_L = 1/2, K_s = 1: ω_a = √2, ω_r = 2, H0 = √2
    P = TwoMassPlant.normalized(1.0)
    assert P.omega_a == approx(math.sqrt(2.0), rel=1e-15)
    assert P.omega_r == approx(2.0, rel=1e-15)
    assert P.resonance_ratio == approx(math.sqrt(2.0), rel=1e-15)


def test_frequencies_are_the_pole_and_zero_of_motor_tf():
    P = TwoMassPlant(0.3, 0.7, 5.0)
    G = control.ss2tf(ref.plant_ss(P.J_M, P.J_L, P.K_s)[0, 0])
    zeros = np.sort(np.abs(G.zeros().imag))
    poles = np.sort(np.abs(G.poles()))
    assert zeros == approx([P.omega_a, P.omega_a], rel=1e-9)
    assert poles == approx([0.0, P.omega_r, P.omega_r], abs=1e-9 * P.omega_r)


def test_with_errors_multiplies():
    P = TwoMassPlant(0.4, 0.6, 2.0)
    Q = P.with_errors(0.1, -0.2, 0.5)
    assert isinstance(Q, TwoMassPlant)
    assert Q.J_M == approx(0.44, rel=1e-15)
    assert Q.J_L == approx(0.48, rel=1e-15)
    assert Q.K_s == approx(3.0, rel=1e-15)
    assert (P.J_M, P.J_L, P.K_s) == (0.4, 0.6, 2.0)   # nominal untouched
    assert P.with_errors() == P
    only = P.with_errors(err_Ks=-0.5)
    assert (only.J_M, only.J_L, only.K_s) == (0.4, 0.6, 1.0)


@pytest.mark.parametrize("name", ["err_JM", "err_JL", "err_Ks"])
@pytest.mark.parametrize("bad", [-1.0, -1.5, -1e9, math.nan, math.inf, -math.inf, "0.1", True, None])
def test_with_errors_rejects(name, bad):
    P = TwoMassPlant(0.4, 0.6, 2.0)
    with pytest.raises(ValueError, match=name):
        P.with_errors(**{name: bad})


def test_with_errors_near_minus_one_is_allowed():
    P = TwoMassPlant(1.0, 1.0, 1.0).with_errors(-0.999, -0.5, 10.0)
    assert P.J_M == approx(1e-3, rel=1e-12)
    assert P.K_s == approx(11.0, rel=1e-15)


@pytest.mark.parametrize("J_M, J_L, K_s", [(0.5, 0.5, 1.0), (1 / 6, 5 / 6, 1.0), (2.0, 0.3, 40.0),
                                           (0.02, 3.0, 1e3)])
def test_motor_tf_matches_equations_of_motion(J_M, J_L, K_s):
    P = TwoMassPlant(J_M, J_L, K_s)
    G = P.motor_tf()
    assert isinstance(G, control.TransferFunction)
    ss = ref.plant_ss(J_M, J_L, K_s)[0, 0]          # T_M -> ω_M from the 3-state model
    w = np.logspace(-2, 2, 301) * P.omega_a * 1.01  # avoid landing exactly on ω_a
    expected = ref.evaluate(ss, w)
    got = G(1j * w)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=0)
    # the same via ss2tf, normalized to a monic denominator
    T = control.ss2tf(ss)
    num_t, den_t = T.num[0][0], T.den[0][0]
    num_g, den_g = G.num[0][0], G.den[0][0]
    num_t, den_t = num_t / den_t[0], den_t / den_t[0]
    num_g, den_g = num_g / den_g[0], den_g / den_g[0]
    np.testing.assert_allclose(den_g, den_t, rtol=1e-10, atol=1e-10 * np.max(np.abs(den_t)))
    np.testing.assert_allclose(num_g, num_t[-len(num_g):], rtol=1e-10,
                               atol=1e-10 * np.max(np.abs(num_t)))


def test_motor_tf_is_rigid_body_at_low_frequency():
    P = TwoMassPlant(0.25, 0.75, 4.0)
    w = 1e-4
    assert P.motor_tf()(1j * w) == approx(1.0 / (1j * w * P.J_total), rel=1e-6)
    w = 1e4   # above resonance only the motor inertia is seen
    assert P.motor_tf()(1j * w) == approx(1.0 / (1j * w * P.J_M), rel=1e-6)


def test_motor_polynomials():
    P = TwoMassPlant(0.25, 0.75, 4.0)
    num, den = P.motor_polynomials()
    np.testing.assert_allclose(num, [0.75, 0.0, 4.0], rtol=1e-15)
    np.testing.assert_allclose(den, [0.25 * 0.75, 0.0, 4.0, 0.0], rtol=1e-15)
