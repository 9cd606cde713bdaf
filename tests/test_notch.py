"""The notch baseline (observer "notch", twomass/notch.py) against independent derivations.

The notch on the torque reference, written here from its formula::

    N(s) = (s^2 + 2 ζ_z ω_n s + ω_n^2) / (s^2 + 2 ζ_p ω_n s + ω_n^2),   T_cmd = N(s) T_ref

and twomass's rule: ω_n = the nominal ω_r = √(K_s (1/J_M + 1/J_L)) (eq. 3), ζ_p = 0.5,
ζ_z = 0.1 ζ_p; the PI gains are the plain PI baseline's, τ = γ_1 √γ_2 / ω_a,
Kp = γ_1 J / τ, KI = Kp / τ (all computed in this file from the scenario's fields).

What is checked against what:

* NotchFilter: validation (the message names the field); its response against the
  dimensionless closed form in x = ω/ω_n (the depth ζ_z/ζ_p and phase 0 at ω_n, the limits
  1 at 0 and ∞, the -3 dB edges ω_n (√(1+ζ_p²) ± ζ_p) of a deep notch, the symmetry
  |N(x)| = |N(1/x)|); its continuous state space by C (jωI - A)^-1 B + D; its discrete form
  (state space and polynomials) against python-control's
  ``sample_system(tf(N), T, "bilinear", prewarp_frequency=ω_n)`` on the unit circle and
  against the bilinear map's closed form N_d(e^{jωT}) = N(j K tan(ωT/2)),
  K = ω_n / tan(ω_n T/2) (exact at ω_n: the prewarping); ω_n T >= π refused;
* notch_for and the "notch" design against the rule computed here; the attenuation at
  ω_r (1 ± 10 %) against its closed form (at least 12.8 dB, as the module docstring says:
  its least is at 0.9);
* every loop of twomass.loops.LOOP_NAMES of ``Scenario(observer="notch").loop()`` against
  a python-control interconnect of the equations of motion (tests/_reference.plant_ss), a
  PI or I-P block and the notch's tf block (frequency responses, poles = eigenvalues);
  the exact identity L_notch = N L_pi; the controller-independent closed loop at a lossless
  plant's resonance; the imaginary-axis cancellation of a deep notch centred on it;
* the sampled loop (sampled_loop) against a python-control discrete block diagram: the
  c2d ZOH plant, sample_system's prewarped bilinear notch, a forward-Euler PI and an
  explicit z^-1 for the computation delay (frequency responses, poles = eigenvalues);
* the numba kernel (twomass.simulate): linear, against python-control forced/step responses
  of those block diagrams; nonlinear, against a solve_ivp model written in this file
  (states ω_M, ω_L, θ, x_I, z and the notch in observable canonical form, T_M = sat(N u),
  backlash dead zone, losses, anti-windup by back-calculation on the notch's output), and a
  plain-Python sampled controller running the notch's difference equation;
* sampled_loop(s).stable against the simulation's stability flag on a grid of T and R0;
* robustness_map cells (observers "pi", "notch") against simulate() of each cell's
  scenario, and its invalid columns against ω_r T >= π computed here;
* the ScenarioError of a sampled notch above the Nyquist frequency.
"""
from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import _reference as ref
from _reference import approx
from twomass import ClosedLoop, Scenario, ScenarioError, TwoMassPlant, robustness_map, simulate
from twomass.loops import LOOP_NAMES
from twomass.notch import DEPTH, ZETA_P, NotchDesign, NotchFilter, notch_for
from twomass.sampled import SampledLoop, sampled_loop
from twomass.simulate import METRIC_NAMES

#: the rule, written here: depth ζ_z/ζ_p = 0.1, width ζ_p = 0.5
RULE_ZETA_P = 0.5
RULE_ZETA_Z = 0.1 * RULE_ZETA_P
#: Manabe's indices (the Scenario defaults) for the PI gains
GAMMA1, GAMMA2 = 2.5, 2.0
LIGHT = dict(shaft_damping=0.05, friction_M=0.02, friction_L=0.03)
HEAVY = dict(shaft_damping=0.4, friction_M=0.05, friction_L=0.1)
NO_ERR = dict(err_JM=0.0, err_JL=0.0, err_Ks=0.0)
E1 = dict(err_JM=0.1, err_JL=0.2, err_Ks=-0.1)
E2 = dict(err_JM=-0.1, err_JL=-0.15, err_Ks=0.2)


# =============================================================== helpers written from formulas
def nominal_inertias(s: Scenario):
    """J_M, J_L, K_s of the nominal plant: J_M = J / (1 + R0), J_L = J R0 / (1 + R0)."""
    R0, J = s.inertia_ratio, s.J_total
    return J / (1.0 + R0), J * R0 / (1.0 + R0), s.K_s


def real_parameters(s: Scenario):
    """J_M, J_L, K_s (nominal (1 + err)) and c_s, B_M, B_L of the real plant."""
    JM, JL, Ks = nominal_inertias(s)
    return (JM * (1 + s.err_JM), JL * (1 + s.err_JL), Ks * (1 + s.err_Ks), s.shaft_damping,
            s.friction_M, s.friction_L)


def omega_r(J_M, J_L, K_s):
    """Resonance √(K_s (1/J_M + 1/J_L)) (eq. 3)."""
    return math.sqrt(K_s * (1.0 / J_M + 1.0 / J_L))


def rule(s: Scenario):
    """(ω_n, ζ_z, ζ_p) of the scenario's notch: the nominal ω_r and the rule's dampings."""
    return omega_r(*nominal_inertias(s)), RULE_ZETA_Z, RULE_ZETA_P


def pi_gains(s: Scenario):
    """Kp, KI of the plain PI baseline: τ = γ_1 √γ_2 / ω_a (nominal), Kp = γ_1 J / τ, KI = Kp/τ."""
    _, JL, Ks = nominal_inertias(s)
    tau = GAMMA1 * math.sqrt(GAMMA2) / math.sqrt(Ks / JL)
    Kp = GAMMA1 * s.J_total / tau
    return Kp, Kp / tau


def n_of_x(x, zz, zp):
    """N at s = j x ω_n in the dimensionless form (1 - x² + 2j ζ_z x) / (1 - x² + 2j ζ_p x)."""
    x = np.asarray(x, dtype=float)
    return (1.0 - x * x + 2j * zz * x) / (1.0 - x * x + 2j * zp * x)


def notch_tf(w, zz, zp, inputs="u", outputs="Tc", name="notch", dt=0):
    """N(s) as a python-control tf, from the formula."""
    return control.tf([1.0, 2.0 * zz * w, w * w], [1.0, 2.0 * zp * w, w * w], dt,
                      inputs=inputs, outputs=outputs, name=name)


def discrete_notch(w, zz, zp, T, **names):
    """python-control's prewarped bilinear transform of N(s)."""
    return control.sample_system(notch_tf(w, zz, zp, **names), T, method="bilinear",
                                 prewarp_frequency=w)


def ss_response(A, B, C, D, points):
    """C (pI - A)^-1 B + D of a SISO realization at complex points p (s or z)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B, C = np.asarray(B, dtype=float).ravel(), np.asarray(C, dtype=float).ravel()
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(p * np.eye(n) - A, B) + float(np.squeeze(D))
                     for p in np.ravel(points)])


def quiet(f, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # unused signals in the sub-interconnections
        return f(*args, **kw)


# =============================================================== (1) NotchFilter
BAD = [
    (dict(omega_n=0.0), "omega_n"), (dict(omega_n=-2.0), "omega_n"),
    (dict(omega_n=math.nan), "omega_n"), (dict(omega_n=math.inf), "omega_n"),
    (dict(omega_n=True), "omega_n"), (dict(omega_n="2"), "omega_n"),
    (dict(zeta_z=-1e-3), "zeta_z"), (dict(zeta_z=math.nan), "zeta_z"),
    (dict(zeta_z=-math.inf), "zeta_z"),
    (dict(zeta_p=0.1), "zeta_p"),                 # = zeta_z: no notch
    (dict(zeta_p=0.05), "zeta_p"),                # < zeta_z: a peak
    (dict(zeta_z=0.0, zeta_p=0.0), "zeta_p"), (dict(zeta_p=math.nan), "zeta_p"),
    (dict(zeta_p=-0.5), "zeta_p"),
]


@pytest.mark.parametrize("kw,field", BAD, ids=[f"{f}={v!r}" for kw, f in BAD
                                               for v in [kw.get(f)]])
def test_bad_parameters_rejected_naming_the_field(kw, field):
    args = dict(omega_n=2.0, zeta_z=0.1, zeta_p=0.5)
    args.update(kw)
    with pytest.raises(ValueError, match=f"^{field} must") as info:
        NotchFilter(**args)
    others = {"omega_n", "zeta_z", "zeta_p"} - {field}
    if field != "zeta_p":                 # "zeta_p must exceed zeta_z" names both, rightly
        assert not any(o in str(info.value) for o in others)


def test_fields_stored_as_float_and_the_edge_values_accepted():
    n = NotchFilter(3, -0.0, 1e-300)           # ζ_z = 0 (infinite depth), ζ_p just above it
    assert (n.omega_n, n.zeta_z, n.zeta_p) == (3.0, 0.0, 1e-300)
    assert all(type(v) is float for v in (n.omega_n, n.zeta_z, n.zeta_p))
    assert math.copysign(1.0, n.zeta_z) == 1.0            # -0.0 stored as 0.0
    assert n.depth == 0.0
    assert NotchFilter(2.0, 0.1, 0.5) == NotchFilter(2.0, 0.1, 0.5)


PARAMS = [(2.0, 0.05, 0.5), (0.37, 0.0, 0.2), (150.0, 0.3, 0.9), (7.0, 0.01, 1.5)]


@pytest.mark.parametrize("w,zz,zp", PARAMS)
def test_response_is_the_closed_form(w, zz, zp):
    n = NotchFilter(w, zz, zp)
    num, den = n.polynomials()
    np.testing.assert_array_equal(num, [1.0, 2 * zz * w, w * w])
    np.testing.assert_array_equal(den, [1.0, 2 * zp * w, w * w])
    x = np.logspace(-3, 3, 241) * 1.0137          # not on x = 1
    np.testing.assert_allclose(n.response(x * w), n_of_x(x, zz, zp), rtol=1e-12, atol=0)
    # and python-control's evaluation of the tf written from the formula
    np.testing.assert_allclose(n.response(x * w), notch_tf(w, zz, zp)(1j * x * w), rtol=1e-11)
    assert n.response(np.ones((2, 3))).shape == (2, 3)
    # at the centre: N(jω_n) = (2j ζ_z)/(2j ζ_p) = ζ_z/ζ_p, real and positive (phase 0)
    c = n.response([w])[0]
    assert n.depth == approx(zz / zp, rel=1e-15)
    if zz > 0:
        assert abs(c) == approx(zz / zp, rel=1e-12)
        assert abs(np.angle(c)) <= 1e-12
    else:
        assert c == 0.0                           # s² + ω_n² at s = jω_n
    # the limits: N - 1 = 2j (ζ_z - ζ_p) x / (1 - x² + 2j ζ_p x), so
    # |N - 1| = 2 (ζ_p - ζ_z) x / |1 - x² + 2j ζ_p x|, of order x at 0 and 1/x at ∞
    for xe in (1e-6, 1e-4, 1e4, 1e6):
        dev = abs(n.response([xe * w])[0] - 1.0)
        exact = 2 * (zp - zz) * xe / abs(1 - xe * xe + 2j * zp * xe)
        assert dev == approx(exact, rel=1e-6)
        small = min(xe, 1 / xe)                 # |1 - x² + 2j ζ_p x| >= |1 - x²|
        assert dev <= 2.0 * (zp - zz) * small / (1 - small ** 2)
    # |N| < 1 at every frequency of a notch (|num|² - |den|² = 4 (ζ_z² - ζ_p²) x² < 0)
    assert np.all(np.abs(n.response(x * w)) < 1.0)


@pytest.mark.parametrize("zp", [0.1, 0.5, 1.0, 2.0])
def test_deep_notch_minus_3_db_edges(zp):
    # ζ_z = 0: |N|² = (1 - x²)² / ((1 - x²)² + 4 ζ_p² x²) = 1/2  <=>  |1 - x²| = 2 ζ_p x
    # <=> x² ± 2 ζ_p x - 1 = 0, whose positive roots are x = √(1 + ζ_p²) ± ζ_p: the band is
    # 2 ζ_p ω_n wide and geometrically centred (x₊ x₋ = 1)
    w = 3.3
    n = NotchFilter(w, 0.0, zp)
    lo, hi = math.sqrt(1 + zp * zp) - zp, math.sqrt(1 + zp * zp) + zp
    assert (hi - lo) * w == approx(2 * zp * w, rel=1e-14)
    assert lo * hi == approx(1.0, rel=1e-14)
    g = np.abs(n.response([lo * w, hi * w]))
    np.testing.assert_allclose(g, 1 / math.sqrt(2), rtol=1e-12)
    inside = np.abs(n.response([lo * w * (1 + 1e-6), hi * w * (1 - 1e-6)]))
    outside = np.abs(n.response([lo * w * (1 - 1e-6), hi * w * (1 + 1e-6)]))
    assert np.all(inside < 1 / math.sqrt(2)) and np.all(outside > 1 / math.sqrt(2))
    assert n.response([w])[0] == 0.0                     # infinite depth at the centre


@pytest.mark.parametrize("w,zz,zp", PARAMS)
def test_gain_is_symmetric_in_log_frequency(w, zz, zp):
    # |N|² = ((1 - x²)²/x² + 4 ζ_z²) / ((1 - x²)²/x² + 4 ζ_p²) and (1 - x²)/x changes only
    # its sign under x -> 1/x: |N(x)| = |N(1/x)| (the phase changes sign)
    n = NotchFilter(w, zz, zp)
    x = np.logspace(-2, 2, 81) * 1.0137
    a, b = n.response(x * w), n.response(w / x)
    np.testing.assert_allclose(np.abs(a), np.abs(b), rtol=1e-10)
    np.testing.assert_allclose(np.angle(a), -np.angle(b), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("w,zz,zp", PARAMS)
def test_continuous_state_space_reproduces_the_response(w, zz, zp):
    n = NotchFilter(w, zz, zp)
    A, B, C, D = n.state_space()
    assert np.shape(A) == (2, 2) and np.shape(B) == (2,) and np.shape(C) == (2,)
    assert np.shape(n.state_space(0)[0]) == (2, 2)
    x = np.logspace(-3, 3, 121) * 1.0137
    np.testing.assert_allclose(ss_response(A, B, C, D, 1j * x * w), n_of_x(x, zz, zp),
                               rtol=1e-11, atol=0)
    # its poles are the roots of s² + 2 ζ_p ω_n s + ω_n²: |p| = ω_n, Re p = -ζ_p ω_n (ζ_p < 1)
    p = np.linalg.eigvals(A)
    assert np.prod(p).real == approx(w * w, rel=1e-12)            # det A = ω_n²
    assert np.sum(p).real == approx(-2 * zp * w, rel=1e-12)        # tr A = -2 ζ_p ω_n
    if zp < 1:
        assert np.abs(p) == approx([w, w], rel=1e-12)


DISCRETE = [(2.0, 0.05, 0.5, T) for T in (1e-3, 0.01, 0.1, 0.5, 1.5)] + \
           [(150.0, 0.3, 0.9, 0.004), (7.0, 0.0, 0.2, 0.3), (0.37, 0.01, 1.5, 2.0)]


@pytest.mark.parametrize("w,zz,zp,T", DISCRETE)
def test_discrete_form_is_python_controls_prewarped_bilinear(w, zz, zp, T):
    n = NotchFilter(w, zz, zp)
    Nd = discrete_notch(w, zz, zp, T)
    assert Nd.dt == T
    num, den = n.discrete_polynomials(T)
    # python-control's coefficients, made monic
    pn, pd = np.ravel(Nd.num[0][0]), np.ravel(Nd.den[0][0])
    np.testing.assert_allclose(num, pn / pd[0], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(den, pd / pd[0], rtol=1e-12, atol=1e-13)
    assert den[0] == 1.0
    wg = np.linspace(1e-6, 0.999, 200) * math.pi / T        # (0, π/T): the unit circle
    z = np.exp(1j * wg * T)
    expected = np.squeeze(control.frequency_response(Nd, wg).complex)
    np.testing.assert_allclose(np.polyval(num, z) / np.polyval(den, z), expected, rtol=1e-9,
                               atol=1e-12)
    A, B, C, D = n.state_space(T)
    assert np.shape(A) == (2, 2)
    np.testing.assert_allclose(ss_response(A, B, C, D, z), expected, rtol=1e-9, atol=1e-12)
    # a digital notch: stable poles inside the unit circle, unit gain at z = 1 (ω = 0) and
    # at z = -1 (N(j∞) = 1: the bilinear map sends ω = π/T to s = ∞)
    assert np.all(np.abs(np.linalg.eigvals(A)) < 1.0)
    assert ss_response(A, B, C, D, [1.0])[0] == approx(1.0, rel=1e-10)
    assert ss_response(A, B, C, D, [-1.0])[0] == approx(1.0, rel=1e-9)


@pytest.mark.parametrize("w,zz,zp,T", DISCRETE)
def test_prewarping_puts_the_centre_exactly_at_omega_n(w, zz, zp, T):
    # s = K (z - 1)/(z + 1) at z = e^{jωT} is s = j K tan(ωT/2); K = ω_n / tan(ω_n T/2) maps
    # ω = ω_n to s = jω_n: N_d(e^{jωT}) = N(j K tan(ωT/2)) everywhere, = N(jω_n) at ω_n
    n = NotchFilter(w, zz, zp)
    num, den = n.discrete_polynomials(T)
    K = w / math.tan(w * T / 2)
    wg = np.linspace(0.01, 0.99, 99) * math.pi / T
    z = np.exp(1j * wg * T)
    np.testing.assert_allclose(np.polyval(num, z) / np.polyval(den, z),
                               n_of_x(K * np.tan(wg * T / 2) / w, zz, zp), rtol=1e-9,
                               atol=1e-12)
    zc = np.exp(1j * w * T)
    A, B, C, D = n.state_space(T)
    for got in (np.polyval(num, zc) / np.polyval(den, zc), ss_response(A, B, C, D, [zc])[0]):
        assert abs(got - zz / zp) <= 1e-10
    # python-control without the prewarping misplaces the centre (K = 2/T puts it at
    # ω = (2/T) atan(ω_n T/2) < ω_n), by more the larger ω_n T (the check can fail)
    plain = control.sample_system(notch_tf(w, zz, zp), T, method="bilinear")
    miss = abs(complex(np.squeeze(control.frequency_response(plain, [w]).complex)) - zz / zp)
    assert miss > (1e-4 if w * T >= 0.1 else 1e-8)


def test_nyquist_refused():
    w = 2.0
    n = NotchFilter(w, 0.05, 0.5)
    T_max = math.pi / w
    for T in (T_max, T_max * (1 + 1e-12), 2.0, 10.0):
        for f in (n.state_space, n.discrete_polynomials):
            with pytest.raises(ValueError, match="Nyquist"):
                f(T)
    n.state_space(T_max * (1 - 1e-9))                       # just below: accepted
    for T in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="sample_time"):
            n.state_space(T)
    # a SampledLoop built directly refuses it too
    s = Scenario(observer="notch", backlash=0.0)
    cl = s.loop()
    with pytest.raises(ValueError, match="Nyquist"):
        SampledLoop(cl.plant, cl.Kp, cl.KI, cl.observer, T_max * 1.01, notch=cl.notch)


# =============================================================== (2) notch_for and the design
RULE_PLANTS = [(1.0, 1.0, 1.0), (0.2, 3.0, 7.0), (5.0, 3.0, 7.0), (0.05, 1e-3, 250.0),
               (20.0, 40.0, 0.3)]


@pytest.mark.parametrize("R0,J,Ks", RULE_PLANTS)
def test_notch_for_centres_on_the_nominal_resonance(R0, J, Ks):
    JM, JL = J / (1 + R0), J * R0 / (1 + R0)
    wr = math.sqrt(Ks * (1 / JM + 1 / JL))
    n = notch_for(TwoMassPlant(JM, JL, Ks))
    assert n.omega_n == approx(wr, rel=1e-14)
    assert (n.zeta_z, n.zeta_p) == (approx(RULE_ZETA_Z, rel=1e-15), RULE_ZETA_P)
    assert n.depth == approx(0.1, rel=1e-14) and DEPTH == 0.1 and ZETA_P == 0.5
    # the scenario's design carries the same notch and the plain PI's gains
    s = Scenario(observer="notch", inertia_ratio=R0, J_total=J, K_s=Ks)
    d = s.design()
    assert isinstance(d, NotchDesign)
    assert d.notch.omega_n == approx(wr, rel=1e-14) and d.notch.zeta_p == RULE_ZETA_P
    assert d.notch.zeta_z == approx(RULE_ZETA_Z, rel=1e-15)
    Kp, KI = pi_gains(s)
    assert (d.Kp, d.KI) == (approx(Kp, rel=1e-13), approx(KI, rel=1e-13))
    assert d.tau == approx(Kp / KI, rel=1e-13)
    pi = s.design("pi")
    assert (d.Kp, d.KI, d.tau) == (pi.Kp, pi.KI, pi.tau) and d.plant == pi.plant
    o = d.observer()
    assert (o.input_gain, o.feedback_gain) == (1.0, 0.0)          # T_ref = u
    # other widths and depths
    m = notch_for(TwoMassPlant(JM, JL, Ks), depth=0.0, zeta_p=0.2)
    assert (m.zeta_z, m.zeta_p) == (0.0, 0.2) and m.omega_n == n.omega_n


@pytest.mark.parametrize("kw,field", [(dict(depth=1.0), "depth"), (dict(depth=-0.01), "depth"),
                                      (dict(depth=math.nan), "depth"),
                                      (dict(zeta_p=0.0), "zeta_p"),
                                      (dict(zeta_p=math.inf), "zeta_p")])
def test_notch_for_rejects(kw, field):
    with pytest.raises(ValueError, match=f"^{field} must"):
        notch_for(TwoMassPlant.normalized(1.0), **kw)


# the rule's attenuation at x = ω/ω_n, ζ_z = 0.05, ζ_p = 0.5 (|N|² in the symmetric form):
# x = 1.1: 1 - x² = -0.21, |N|² = (0.21² + 0.11²)/(0.21² + 1.1²) = 0.0562/1.2541,
#          |N| = 0.21169 (the docstring's "0.211"), 13.49 dB;
# x = 0.9: 1 - x² = 0.19, |N|² = (0.19² + 0.09²)/(0.19² + 0.9²) = 0.0442/0.8461,
#          |N| = 0.22856, 12.82 dB (0.9 is further from 1 than 1/1.1 in log frequency);
# the 13 dB band, |N| = g = 10^(-13/20): u = (1 - x²)/x with u² = 4 (ζ_p² g² - ζ_z²)/(1 - g²),
#          x = (|u| + √(u² + 4))/2 = 1.10802 and its inverse 0.90251
ATTENUATION = {1.1: math.sqrt(0.0562 / 1.2541), 0.9: math.sqrt(0.0442 / 0.8461)}


def test_rule_attenuation_near_the_centre():
    n = notch_for(TwoMassPlant.normalized(1.0))        # ω_r = 2
    for x, g in ATTENUATION.items():
        assert abs(n.response([x * 2.0])[0]) == approx(g, rel=1e-12)
    assert ATTENUATION[1.1] == approx(0.211, abs=1e-3)
    assert -20 * math.log10(ATTENUATION[1.1]) == approx(13.49, abs=0.01)
    assert -20 * math.log10(ATTENUATION[0.9]) == approx(12.82, abs=0.01)
    g13 = 10 ** (-13 / 20)
    u = math.sqrt(4 * (RULE_ZETA_P ** 2 * g13 ** 2 - RULE_ZETA_Z ** 2) / (1 - g13 ** 2))
    x13 = (u + math.sqrt(u * u + 4)) / 2
    assert x13 == approx(1.10802, abs=1e-5)
    for x in (x13, 1 / x13):
        assert abs(n.response([x * 2.0])[0]) == approx(g13, rel=1e-12)
    # over ±20 % stiffness (ω ∝ √K_s: x in [√0.8, √1.2]) the least attenuation is at √0.8
    x = np.linspace(math.sqrt(0.8), math.sqrt(1.2), 2001)
    att = -20 * np.log10(np.abs(n.response(x * 2.0)))
    assert att.min() == approx(-20 * math.log10(abs(n_of_x(math.sqrt(0.8), 0.05, 0.5))),
                               rel=1e-12)
    assert 12.4 < att.min() < 12.5
    # and 13 dB or more on [1/1.108, 1.108] = [0.9025, 1.108]: x = 1.1 is inside, 0.9 not
    assert np.all(-20 * np.log10(np.abs(n.response(np.linspace(1 / x13, x13, 501) * 2.0)))
                  >= 13.0 - 1e-9)


def test_docstring_claim_12_8_db_over_plus_minus_10_percent():
    """twomass/notch.py: over ω_r (1 ± 10 %) the rule's notch attenuates by 12.8 dB or more
    (the largest |N| there is at x = 0.9: √(0.0442/0.8461) = 0.2286, 12.82 dB; the first
    version of the docstring said 13 dB, derived at x = 1.1 alone)."""
    n = notch_for(TwoMassPlant.normalized(1.0))
    x = np.linspace(0.9, 1.1, 201)
    att = -20 * np.log10(np.abs(n.response(x * n.omega_n)))
    assert np.all(att >= 12.8) and att.min() == pytest.approx(12.82, abs=0.005)
    assert not np.all(att >= 13.0)


# =============================================================== (3) the continuous loop
def controller_blocks(Kp, KI, path):
    """err (e = w_ref - w_M) and the PI (u = Kp e + KI ∫e) or I-P (u = KI ∫e - Kp w_M)."""
    err = control.summing_junction(inputs=["w_ref", "-w_M"], output="e", name="err")
    if path == "pi":
        ctrl = ref.pi_ss(Kp, KI)
    else:
        ctrl = control.ss([[0.0]], [[1.0, 0.0]], [[KI]], [[0.0, -Kp]], inputs=["e", "w_M"],
                          outputs=["u"], states=["xi"], name="ip")
    return err, ctrl


def continuous_loops(s: Scenario):
    """Every loop of LOOP_NAMES with the notch tf between the controller's u and T_M."""
    JM, JL, Ks, c, BM, BL = real_parameters(s)
    P = ref.plant_ss(JM, JL, Ks, c_s=c, B_M=BM, B_L=BL)
    Kp, KI = pi_gains(s)
    w, zz, zp = rule(s)
    N = notch_tf(w, zz, zp, inputs="u", outputs="T_M")
    err, ctrl = controller_blocks(Kp, KI, s.reference_path)
    closed = quiet(control.interconnect, [P, err, ctrl, N], inputs=["w_ref", "T_L"],
                   outputs=["w_M", "w_L", "T_M"])
    observed = quiet(control.interconnect, [P, N], inputs=["u", "T_L"], outputs=["w_M"])
    open_ = quiet(control.interconnect, [P, ref.pi_ss(Kp, KI), N], inputs=["e", "T_L"],
                  outputs=["w_M"])
    return {"closed": closed, "ref_to_omega_M": closed[0, 0], "ref_to_omega_L": closed[1, 0],
            "load_to_omega_M": closed[0, 1], "load_to_omega_L": closed[1, 1],
            "plant_observed": observed[0, 0], "plant_bare": P[0, 0], "open_loop": open_[0, 0]}


CONT_CASES = [(R0, err, loss, path) for R0 in (0.2, 1.0, 5.0)
              for err, loss in (("none", "none"), ("e1", "none"), ("e2", "light"),
                                ("e1", "heavy"))
              for path in ("pi", "ip")]
ERRS = {"none": NO_ERR, "e1": E1, "e2": E2}
LOSSES = {"none": {}, "light": LIGHT, "heavy": HEAVY}


def cont_scenario(R0, err, loss, path, **kw):
    return Scenario(observer="notch", inertia_ratio=R0, J_total=3.0, K_s=7.0,
                    reference_path=path, **ERRS[err], **LOSSES[loss], **kw)


@pytest.mark.parametrize("R0,err,loss,path", CONT_CASES)
def test_continuous_loops_match_interconnect(R0, err, loss, path):
    s = cont_scenario(R0, err, loss, path)
    cl = s.loop()
    assert isinstance(cl, ClosedLoop) and cl.notch is not None
    loops = continuous_loops(s)
    wa = math.sqrt(s.K_s / nominal_inertias(s)[1])
    w = np.logspace(-2, 2, 161) * wa * 1.0137          # not on ω_a, ω_r, ω_n
    got = cl.frequency_response(w)
    assert tuple(got) == LOOP_NAMES
    for name in LOOP_NAMES:
        expected = ref.evaluate(loops[name], w)
        # both are exact evaluations of a 6th-order loop: rounding only (measured <= 7e-14)
        np.testing.assert_allclose(got[name], expected, rtol=1e-10, atol=0, err_msg=name)
    # poles: the interconnect's eigenvalues (plant 3, integrator 1, notch 2)
    eig = np.linalg.eigvals(loops["closed"].A)
    assert len(cl.poles) == len(eig) == 6
    assert ref.match_roots(cl.poles, eig, 1e-9)
    assert cl.stable == bool(np.all(eig.real < 0))
    poly = ref.char_poly(loops["closed"])
    Phi = cl.characteristic_polynomial
    np.testing.assert_allclose(Phi / Phi[0], poly, rtol=1e-8, atol=1e-10 * np.max(np.abs(poly)))
    # the plain PI is another loop (the notch is in the comparison): 4 poles, other response
    pi = s.replace(observer="pi").loop()
    assert len(pi.poles) == 4
    wr = omega_r(*real_parameters(s)[:3])
    x = np.array([0.9, 1.1]) * wr
    assert np.all(np.abs(cl.frequency_response(x, ["open_loop"])["open_loop"]
                         / pi.frequency_response(x, ["open_loop"])["open_loop"] - 1) > 0.1)


@pytest.mark.parametrize("R0,err,loss", [(0.2, "e1", "none"), (1.0, "none", "none"),
                                         (5.0, "e2", "light")])
def test_open_loop_is_the_notch_times_the_pi_loop(R0, err, loss):
    """L_notch = N L_pi and P_observed,notch = N P_observed,pi exactly (T_M = N u), so at the
    nominal ω_r the notch divides |L| by the depth ζ_p/ζ_z = 10, and at ω_r (1 ± 10 %) by
    1/|N| = 4.38 (0.9) and 4.72 (1.1); the closed loops with reference path "pi" and "ip"
    share L."""
    s = cont_scenario(R0, err, loss, "pi")
    w, zz, zp = rule(s)
    notch, pi = s.loop(), s.replace(observer="pi").loop()
    grid = np.logspace(-2, 2, 201) * w * 1.0137
    N = n_of_x(grid / w, zz, zp)
    for name in ("open_loop", "plant_observed"):
        a = notch.frequency_response(grid, [name])[name]
        b = pi.frequency_response(grid, [name])[name]
        np.testing.assert_allclose(a, N * b, rtol=1e-10, err_msg=name)
    # at ω_r (1 ± 10 %) and at ω_r: unless the real resonance sits there (then L_pi = ∞)
    wr_real = omega_r(*real_parameters(s)[:3])
    for x, ratio in ((0.9, ATTENUATION[0.9]), (1.1, ATTENUATION[1.1]), (1.0, 0.1)):
        if abs(x * w / wr_real - 1) < 1e-3:
            continue
        La = notch.frequency_response([x * w], ["open_loop"])["open_loop"][0]
        Lb = pi.frequency_response([x * w], ["open_loop"])["open_loop"][0]
        assert abs(La) / abs(Lb) == approx(ratio, rel=1e-9)
    ip = s.replace(reference_path="ip").loop()
    np.testing.assert_allclose(ip.frequency_response(grid, ["open_loop"])["open_loop"],
                               notch.frequency_response(grid, ["open_loop"])["open_loop"],
                               rtol=1e-12)
    assert ref.match_roots(ip.poles, notch.poles, 1e-9)


@pytest.mark.parametrize("R0", [0.2, 1.0, 5.0])
@pytest.mark.parametrize("observer", ["pi", "notch"])
def test_closed_loop_at_the_resonance_of_a_lossless_plant(observer, R0):
    """At s = jω_r of a lossless plant (D_p(jω_r) = 0) the plant's gain is infinite and so is
    L, as long as N(jω_r) ≠ 0: ω_M/ω_ref = L/(1 + L) = 1, and ω_L/ω_M = K_s/(K_s - J_L ω_r²)
    = 1/(1 - (1 + J_L/J_M)) = -J_M/J_L, whatever the controller: the notch cannot change the
    closed loop at the resonance itself (it changes how near the poles stay to it)."""
    s = Scenario(observer=observer, inertia_ratio=R0, err_JM=0.1, err_JL=-0.2, err_Ks=0.15)
    JM, JL, Ks = real_parameters(s)[:3]
    wr = omega_r(JM, JL, Ks)
    fr = s.loop().frequency_response([wr])
    assert fr["ref_to_omega_M"][0] == approx(1.0, rel=1e-8)
    assert fr["ref_to_omega_L"][0] == approx(-JM / JL, rel=1e-8)
    # the load path: D_p ω_M = N_L T_M - C T_L with T_M = -(Kp + KI/s) N ω_M and D_p = 0
    # gives ω_M/T_L = -C/(N_L (Kp + KI/s) N) = (J_M/J_L)/((Kp + KI/(jω_r)) N(jω_r)): the
    # notch lets a load at the resonance through 1/|N(jω_r)| times more than the PI
    Kp, KI = pi_gains(s)
    w, zz, zp = rule(s)
    N = n_of_x(wr / w, zz, zp) if observer == "notch" else 1.0
    assert fr["load_to_omega_M"][0] == approx((JM / JL) / ((Kp + KI / (1j * wr)) * N), rel=1e-8)


def test_deep_notch_on_the_real_resonance_leaves_imaginary_poles():
    """ζ_z = 0 centred exactly on a lossless plant's ω_r cancels the plant's pole pair with
    its zeros: Φ = s Q + num_u N_n N_L (Kp s + KI) with D_p and N_n both 0 at ±jω_r, so ±jω_r
    stay closed-loop poles (the loop is not asymptotically stable). The rule's finite depth
    0.1 keeps them off the axis (the module docstring's reason)."""
    P = TwoMassPlant.normalized(1.0, 3.0, 7.0)
    s = Scenario(observer="notch", J_total=3.0, K_s=7.0, **NO_ERR)
    wr = omega_r(*nominal_inertias(s))
    d = s.design()
    deep = ClosedLoop(P, d.Kp, d.KI, d.observer(), notch=NotchFilter(wr, 0.0, RULE_ZETA_P))
    p = deep.poles
    assert np.min(np.abs(p - 1j * wr)) <= 1e-7 * wr and np.min(np.abs(p + 1j * wr)) <= 1e-7 * wr
    # on the axis to rounding (ClosedLoop.stable, Re p < 0 without a tolerance, then reads
    # the sign of a rounding error: measured Re = -1.4e-15, so it is not asserted here)
    pair = p[np.argsort(np.abs(np.abs(p.imag) - wr))[:2]]
    assert np.all(np.abs(pair.real) <= 1e-9 * wr)
    # the same in the interconnect built from the formulas
    JM, JL, Ks = nominal_inertias(s)
    Kp, KI = pi_gains(s)
    err, ctrl = controller_blocks(Kp, KI, "pi")
    blocks = [ref.plant_ss(JM, JL, Ks), err, ctrl, notch_tf(wr, 0.0, RULE_ZETA_P, "u", "T_M")]
    eig = np.linalg.eigvals(quiet(control.interconnect, blocks, inputs=["w_ref", "T_L"],
                                  outputs=["w_M", "w_L"]).A)
    assert ref.match_roots(p, eig, 1e-7)
    rule_loop = s.loop()
    assert rule_loop.stable and rule_loop.poles.real.max() < -1e-3


# =============================================================== (4) the sampled loop
def sampled_block_diagram(s: Scenario):
    """The sampled notch loop from python-control pieces and interconnect: c2d ZOH plant,
    sample_system's prewarped bilinear notch between u and the torque, a z^-1 between the
    notch's output and the plant with a computation delay, PI with a forward-Euler
    integrator u_k = Kp (β r_k - ω_M,k) + KI T Σ_{i<k} e_i."""
    T = s.sample_time
    JM, JL, Ks, c, BM, BL = real_parameters(s)
    A = [[-(c + BM) / JM, c / JM, -Ks / JM], [c / JL, -(c + BL) / JL, Ks / JL], [1, -1, 0]]
    Bc = [[1 / JM, 0], [0, -1 / JL], [0, 0]]
    plant = control.c2d(control.ss(A, Bc, [[1, 0, 0], [0, 1, 0]], 0), T, "zoh",
                        inputs=["TM", "TL"], outputs=["wM", "wL"], name="plant")
    delay = s.computation_delay
    w, zz, zp = rule(s)
    notch = discrete_notch(w, zz, zp, T, inputs="u", outputs="TMc" if delay else "TM")
    blocks = [plant, notch]
    if delay:
        blocks.append(control.tf([1], [1, 0], dt=T, inputs="TMc", outputs="TM", name="delay"))
    Kp, KI = pi_gains(s)
    beta = 1.0 if s.reference_path == "pi" else 0.0
    ctrl = [control.tf([KI * T], [1, -1], dt=T, inputs="e", outputs="ui", name="integ"),
            control.ss([], [], [], [[beta * Kp, -Kp]], dt=T, inputs=["r", "wM"], outputs="up",
                       name="prop"),
            control.summing_junction(["r", "-wM"], "e", name="err", dt=T),
            control.summing_junction(["ui", "up"], "u", name="usum", dt=T)]
    closed = quiet(control.interconnect, blocks + ctrl, inplist=["r", "TL"],
                   outlist=["wM", "wL"], dt=T)
    observed = quiet(control.interconnect, blocks, inplist=["u", "TL"], outlist=["wM"], dt=T)
    pi_e = control.tf([Kp, KI * T - Kp], [1, -1], dt=T)             # Kp + KI T/(z - 1)
    bare = plant[0, 0]
    if delay:
        bare = control.series(control.tf([1], [1, 0], dt=T), bare)
    return {"closed": closed, "ref_to_omega_M": closed[0, 0], "ref_to_omega_L": closed[1, 0],
            "load_to_omega_M": closed[0, 1], "load_to_omega_L": closed[1, 1],
            "plant_observed": observed[0, 0], "plant_bare": bare,
            "open_loop": control.series(pi_e, observed[0, 0])}


SAMPLED_CASES = [(T, R0, path, extra) for T in (0.01, 0.1) for R0 in (0.2, 1.0, 5.0)
                 for path, extra in (("pi", ""), ("ip", ""), ("pi", "delay"),
                                     ("ip", "delay+losses"))]


def sampled_scenario(T, R0, path, extra, **kw):
    return Scenario(observer="notch", inertia_ratio=R0, sample_time=T, reference_path=path,
                    computation_delay="delay" in extra, **E2,
                    **(LIGHT if "losses" in extra else {}), **kw)


@pytest.mark.parametrize("T,R0,path,extra", SAMPLED_CASES)
def test_sampled_loops_match_block_diagram(T, R0, path, extra):
    s = sampled_scenario(T, R0, path, extra)
    sl = sampled_loop(s)
    assert sl.notch is not None and sl.computation_delay == ("delay" in extra)
    assert sl.states == ("omega_M", "omega_L", "theta", "x_I", "n_1", "n_2") \
        + (("T_prev",) if "delay" in extra else ())
    bd = sampled_block_diagram(s)
    w = np.logspace(-2, 0, 60) * sl.nyquist * 0.999
    got = sl.frequency_response(w)
    for name in LOOP_NAMES:
        expected = np.squeeze(control.frequency_response(bd[name], w).complex)
        # two exact evaluations of 6- or 7-state discrete loops: rounding only (measured
        # <= 5e-12 relative; test_sampled's bound)
        np.testing.assert_allclose(got[name], expected, rtol=1e-8,
                                   atol=1e-12 * np.max(np.abs(expected)), err_msg=name)
    # poles: the block diagram's eigenvalues (no observer: no duplicated filter pole)
    eig = np.linalg.eigvals(bd["closed"].A)
    assert len(sl.poles_z) == len(eig) == 6 + ("delay" in extra)
    assert ref.match_roots(sl.poles_z, eig, 1e-9)
    assert sl.stable == bool(np.all(np.abs(eig) < 1.0))
    # the plain PI's sampled loop is another one (the notch is in the comparison)
    pi = sampled_loop(s.replace(observer="pi"))
    assert len(pi.poles_z) == len(eig) - 2


# =============================================================== (5) the kernel
T_D, T_END = 9.6, 20.0       # the load step on the grid of both periods (0.01 s, 0.1 s)


def step(sys, n):
    """python-control's discrete step response at k = 0 .. n-1."""
    return np.asarray(control.step_response(sys, timepts=np.arange(n) * sys.dt).outputs,
                      dtype=float).ravel()


def superposed(s, get, output, n):
    """ω at t = kT: reference step response + load step response delayed to t_d."""
    T = s.sample_time
    kd = int(round(s.disturbance_time / T))
    assert abs(kd * T - s.disturbance_time) < 1e-12
    yr, yl = step(get(f"ref_to_{output}"), n), step(get(f"load_to_{output}"), n)
    return s.ref_step * yr + s.disturbance_step * np.concatenate([np.zeros(kd), yl[:n - kd]])


def forced(s, t):
    """(ω_M, ω_L, T_M) of the continuous interconnect: reference step + load step at t_d."""
    return ref.step_superposition(continuous_loops(s)["closed"], s, t)


def linear(**kw):
    return Scenario(**{"observer": "notch", "backlash": 0.0, "torque_limit": math.inf, **kw})


@pytest.mark.parametrize("kw", [dict(), dict(inertia_ratio=0.2, **E2), dict(inertia_ratio=5.0),
                                dict(inertia_ratio=2.0, reference_path="ip", **HEAVY)],
                         ids=["default", "R0=0.2", "R0=5", "ip+losses"])
def test_kernel_linear_continuous_equals_forced_response(kw):
    s = linear(**kw)
    r = simulate(s)
    assert r.diverged_at == math.inf
    y = forced(s, r.t)
    # both exact (the kernel's piecewise matrix exponential, python-control's for a
    # piecewise-constant input): rounding only, measured <= 2.6e-12;
    # bound 1e-6 as in tests/test_losses.py
    assert np.max(np.abs(y[0] - r.omega_M)) <= 1e-6
    assert np.max(np.abs(y[1] - r.omega_L)) <= 1e-6
    # the plain PI runs differently (the comparison sees the notch)
    r0 = simulate(s.replace(observer="pi"))
    assert np.max(np.abs(r0.omega_L - r.omega_L)) > 1e-2
    # the applied torque is the notch's output N(s) u (the interconnect's T_M)
    assert np.max(np.abs(y[2] - r.T_M)) <= 1e-6


SAMPLED_KERNEL = [(T, R0, d, path) for T in (0.01, 0.1) for R0 in (1.0, 5.0)
                  for d in (False, True) for path in ("pi", "ip")
                  if (T, path) != (0.01, "ip")]


@pytest.mark.parametrize("T,R0,delay,path", SAMPLED_KERNEL)
def test_kernel_linear_sampled_equals_step_responses(T, R0, delay, path):
    s = linear(sample_time=T, inertia_ratio=R0, computation_delay=delay, reference_path=path,
               t_end=T_END, disturbance_time=T_D)
    sl = sampled_loop(s)
    assert sl.stable
    r = simulate(s, n_points=2001)                    # output spacing 0.01 s: T a multiple
    every = int(round(T / (r.t[1] - r.t[0])))
    assert np.allclose(r.t[::every], np.arange(len(r.t[::every])) * T, atol=1e-12)
    n = len(r.t[::every])
    bd = sampled_block_diagram(s)
    for i, output in enumerate(("omega_M", "omega_L")):
        sim = (r.omega_M, r.omega_L)[i][::every]
        # the exact discrete loop: rounding only (measured <= 1.2e-13)
        np.testing.assert_allclose(superposed(s, sl.ss, output, n), sim, rtol=0, atol=1e-11)
        # the independent block diagram (python-control's realization of the pieces;
        # measured <= 4.9e-13)
        np.testing.assert_allclose(superposed(s, bd.get, output, n), sim, rtol=0, atol=1e-9)
    # the torque is held over each period
    held = r.T_M[every - 1::every]
    assert np.max(np.abs(r.T_M[::every][:len(held)] - held)) < 1e-12


# ---------------------------------------------------------------- the nonlinear reference
def notch_observable(w, zz, zp):
    """N(s) = 1 + ((b1 - a1) s + (b0 - a0)) / (s² + a1 s + a0) in observable canonical form:
    n1' = -a1 n1 + n2 + (b1 - a1) u, n2' = -a0 n1 + (b0 - a0) u, T_cmd = n1 + u."""
    a1, a0, b1, b0 = 2 * zp * w, w * w, 2 * zz * w, w * w
    return a1, a0, b1 - a1, b0 - a0


def dead_zone_torque(Ks, c, bl, th, dth):
    if th > bl:
        return Ks * (th - bl) + c * dth
    if th < -bl:
        return Ks * (th + bl) + c * dth
    return 0.0


def nonlinear_reference(s: Scenario, t_eval):
    """Plain-Python model of the notch loop, DOP853 (rtol 1e-13) split at the load step.

    States ω_M, ω_L, θ, x_I, z, n1, n2:  T_ref = u (PI or I-P), T_cmd = N(s) T_ref (the
    notch before the limiter), T_M = sat(T_cmd), x_I' = e + (T_M - T_cmd)/Kp with
    anti-windup, and the unused observer z' = ω_o (T_M + ω_o J_n ω_M - z),
    d̂ = z - ω_o J_n ω_M (fast cut-off, nominal J_M). Returns ω_M, ω_L, T_M, d̂ on t_eval.
    """
    JM, JL, Ks, c, BM, BL = real_parameters(s)
    Kp, KI = pi_gains(s)
    w, zz, zp = rule(s)
    a1, a0, c1, c0 = notch_observable(w, zz, zp)
    Jn = nominal_inertias(s)[0]
    wo = s.fast_cutoff_ratio * w
    bl, lim, r_ = s.backlash, s.torque_limit, s.ref_step
    beta = 1.0 if s.reference_path == "pi" else 0.0

    def torques(x):
        wM, wL, th, xI, z, n1, n2 = x
        u = Kp * (beta * r_ - wM) + KI * xI
        Tc = n1 + u
        return u, Tc, min(max(Tc, -lim), lim)

    def rhs(t, x, TL):
        wM, wL, th, xI, z, n1, n2 = x
        u, Tc, TM = torques(x)
        Ts = dead_zone_torque(Ks, c, bl, th, wM - wL)
        dxI = (r_ - wM) + ((TM - Tc) / Kp if s.anti_windup else 0.0)
        return [(TM - Ts - BM * wM) / JM, (Ts - TL - BL * wL) / JL, wM - wL, dxI,
                wo * (TM + wo * Jn * wM - z), -a1 * n1 + n2 + c1 * u, -a0 * n1 + c0 * u]

    out = np.full((4, t_eval.size), np.nan)
    x = np.zeros(7)
    for t0, t1, TL in ((0.0, s.disturbance_time, 0.0),
                       (s.disturbance_time, s.t_end, s.disturbance_step)):
        if t1 <= t0:
            continue
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-13, atol=1e-14,
                        dense_output=True, args=(TL,))
        assert sol.success, sol.message
        m = (t_eval >= t0) & (t_eval <= t1)
        X = sol.sol(t_eval[m])
        out[0, m], out[1, m] = X[0], X[1]
        out[2, m] = [torques(X[:, k])[2] for k in range(X.shape[1])]
        out[3, m] = X[4] - wo * Jn * X[0]
        x = sol.y[:, -1]
    return out


NONLINEAR = {  # t_end 30 s, load step at 15 s
    "backlash+limit": dict(torque_limit=0.6),
    "limit+antiwindup": dict(torque_limit=0.6, anti_windup=True, backlash=0.0),
    "backlash+losses": dict(backlash=0.05, torque_limit=math.inf, **LIGHT),
    "ip+R0=0.2": dict(inertia_ratio=0.2, reference_path="ip", torque_limit=2.0, **E2),
    "R0=5+limit+aw": dict(inertia_ratio=5.0, torque_limit=0.7, anti_windup=True,
                          backlash=0.02, **HEAVY),
}


def check_nonlinear(s, n_points):
    r = simulate(s, n_points=n_points)
    assert r.diverged_at == math.inf
    want = nonlinear_reference(s, r.t)
    # the kernel integrates exactly between located switches, DOP853 to rtol 1e-13 (its
    # error control steps down at the kinks of sat and the dead zone): the bound 1e-5 of
    # tests/test_simulate_accuracy.py, and for the speeds a regression guard 1e-8. At rtol
    # 1e-12 the reference's own error reached 1.2e-8 on one machine (R0 = 0.05, limit with
    # anti-windup; at most 3.4e-9 on another), 6.7e-10 at 1e-13 and 5.6e-11 at 1e-14,
    # converging on the kernel's. d̂ = z - ω_o J_n ω_M (ω_o = 20 ω_r, up to 94 rad/s:
    # ω_o J_n = 89 at R0 = 0.05) amplifies the reference's own error: measured up to 4.0e-6
    # at rtol 1e-12, 5.8e-7 at 1e-13 and 5.6e-8 at 1e-14, so only the 1e-5
    for got, i, guard in ((r.omega_M, 0, 1e-8), (r.omega_L, 1, 1e-8), (r.d_hat, 3, 1e-5)):
        e = np.max(np.abs(got - want[i]))
        assert e <= 1e-5 and e <= guard, (i, e)
    # T_M = sat(N u) is a function of the state
    assert np.max(np.abs(r.T_M - want[2])) <= 1e-8
    return r


@pytest.mark.parametrize("case", list(NONLINEAR))
def test_kernel_nonlinear_matches_solve_ivp(case):
    s = Scenario(observer="notch", t_end=30.0, disturbance_time=15.0, **NONLINEAR[case])
    r = check_nonlinear(s, 1501)
    if math.isfinite(s.torque_limit) and s.torque_limit < 1:
        # the limiter is active (the case exercises it)
        assert np.max(np.abs(r.T_M)) == approx(s.torque_limit, rel=1e-12)
        assert r.metrics["saturation_fraction"] > 0
    if s.anti_windup:
        # without anti-windup the run is another one (the test sees the back-calculation)
        off = simulate(s.replace(anti_windup=False), n_points=1501)
        assert np.max(np.abs(off.omega_L - r.omega_L)) > 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("R0", [0.05, 0.3, 1.0, 3.0, 20.0])
@pytest.mark.parametrize("kw", [dict(torque_limit=0.5), dict(torque_limit=0.5, anti_windup=True),
                                dict(backlash=0.08, torque_limit=math.inf, **HEAVY),
                                dict(reference_path="ip", **E2)],
                         ids=["limit", "limit+aw", "backlash+heavy", "ip+e2"])
def test_kernel_nonlinear_sweep_matches_solve_ivp(R0, kw):
    """The default 50 s scenario (load step at 25 s) over the Scenario's range of R0."""
    check_nonlinear(Scenario(observer="notch", inertia_ratio=R0, **kw), 2001)


def sampled_nonlinear_reference(s: Scenario, t_out):
    """Plain-Python sampled notch loop: at t = kT, e_k = r - ω_M, u_k (PI or I-P), the notch's
    difference equation y_k = b0 u_k + b1 u_k-1 + b2 u_k-2 - a1 y_k-1 - a2 y_k-2 (python-
    control's prewarped bilinear coefficients), T_k = sat(y_k), applied over [kT, (k+1)T)
    (with the delay: T_k-1), x_I += T e_k (+ T (T_k - y_k)/Kp with anti-windup); the plant
    with backlash and losses integrated by DOP853 between the samples."""
    JM, JL, Ks, c, BM, BL = real_parameters(s)
    Kp, KI = pi_gains(s)
    w, zz, zp = rule(s)
    T = s.sample_time
    Nd = discrete_notch(w, zz, zp, T)
    b = np.ravel(Nd.num[0][0]) / np.ravel(Nd.den[0][0])[0]
    a = np.ravel(Nd.den[0][0]) / np.ravel(Nd.den[0][0])[0]
    bl, lim, r_ = s.backlash, s.torque_limit, s.ref_step
    beta = 1.0 if s.reference_path == "pi" else 0.0

    def plant(t, x, TM, TL):
        wM, wL, th = x
        Ts = dead_zone_torque(Ks, c, bl, th, wM - wL)
        return [(TM - Ts - BM * wM) / JM, (Ts - TL - BL * wL) / JL, wM - wL]

    x, xI = np.zeros(3), 0.0
    us, ys = [0.0, 0.0], [0.0, 0.0]            # u_k-1, u_k-2 and y_k-1, y_k-2
    T_prev = 0.0
    out = np.full((2, t_out.size), np.nan)
    td = s.disturbance_time
    for k in range(int(round(s.t_end / T))):
        t0, t1 = k * T, (k + 1) * T
        e = r_ - x[0]
        u = Kp * (beta * r_ - x[0]) + KI * xI
        y = b[0] * u + b[1] * us[0] + b[2] * us[1] - a[1] * ys[0] - a[2] * ys[1]
        us, ys = [u, us[0]], [y, ys[0]]
        Tk = min(max(y, -lim), lim)
        applied, T_prev = (T_prev, Tk) if s.computation_delay else (Tk, Tk)
        xI += T * e + (T * (Tk - y) / Kp if s.anti_windup else 0.0)
        pieces = [(t0, td, 0.0), (td, t1, s.disturbance_step)] if t0 < td < t1 else \
            [(t0, t1, s.disturbance_step if t0 >= td - 1e-12 else 0.0)]
        for p0, p1, TL in pieces:
            sol = solve_ivp(plant, (p0, p1), x, method="DOP853", rtol=1e-12, atol=1e-13,
                            args=(applied, TL), dense_output=True)
            m = (t_out >= p0 - 1e-12) & (t_out <= p1 + 1e-12)
            if m.any():
                out[:, m] = sol.sol(np.clip(t_out[m], p0, p1))[:2]
            x = sol.y[:, -1]
    return out


SAMPLED_NONLINEAR = {  # t_end 30 s, load step at 15 s
    "limit": dict(torque_limit=0.6),
    "limit+aw+delay": dict(torque_limit=0.6, anti_windup=True, computation_delay=True),
    "ip+losses+R0=2": dict(reference_path="ip", inertia_ratio=2.0, backlash=0.04,
                           torque_limit=0.7, **LIGHT),
}


@pytest.mark.parametrize("case", list(SAMPLED_NONLINEAR))
def test_kernel_sampled_nonlinear_matches_plain_python(case):
    s = Scenario(observer="notch", sample_time=0.05, t_end=20.0, disturbance_time=10.0,
                 **SAMPLED_NONLINEAR[case])
    r = simulate(s, n_points=401)
    assert r.diverged_at == math.inf
    want = sampled_nonlinear_reference(s, r.t)
    # the same held torques; between samples both integrate the plant (exactly, and DOP853
    # at rtol 1e-12): measured <= 2.2e-11, test_sampled's bound 1e-9
    err = max(np.max(np.abs(want[0] - r.omega_M)), np.max(np.abs(want[1] - r.omega_L)))
    assert err <= 1e-9, err
    # every case reaches the limiter (the comparison exercises it)
    assert np.max(np.abs(r.T_M)) == approx(s.torque_limit, rel=1e-12)


# =============================================================== (6) loop and simulation agree
AGREE_T = (0.02, 0.1, 0.3, 0.5, 0.8)


def test_sampled_loop_and_simulation_agree_on_stability():
    """sampled_loop(s).stable and simulate(s).metrics["stable"] agree for the notch on a grid
    of periods and inertia ratios of the linear scenario, with and without the computation
    delay; both verdicts occur with each setting (asserted).

    The flag compares the tail's RMS over the last W = 20 s with the 20 s before (unstable
    when >= 90 %): a mode e^{σt} reads unstable for e^{20 σ} >= 0.9, σ >= -0.0053 1/s, so a
    100 s run cannot tell the loops with |σ| < 0.01 1/s (e^{-0.2} = 0.82); the notch leaves a
    lightly damped pair near ω_r (σ = -0.016 1/s continuous at R0 = 0.2), and three cells of
    this grid are that close (measured σ = 0.0008, 0.0018, -0.0014 1/s): left out, counted."""
    seen, close = set(), []
    for T in AGREE_T:
        for R0 in (0.2, 1.0, 5.0):
            for d in (False, True):
                s = linear(sample_time=T, inertia_ratio=R0, computation_delay=d, t_end=100.0,
                           disturbance_time=50.0)
                sl = sampled_loop(s)
                sigma = sl.poles.real.max()
                assert bool(sigma < 0) is sl.stable
                if abs(sigma) < 0.01:
                    close.append((T, R0, d))
                    continue
                flag = simulate(s).metrics["stable"]
                assert flag is sl.stable, (T, R0, d, sigma)
                seen.add((d, flag))
    assert len(close) <= 3, close
    assert seen == {(d, f) for d in (False, True) for f in (False, True)}


# =============================================================== (7) the robustness map
def assert_cell_equals_simulate(m, obs, i, j, base):
    own = base.replace(observer=obs, inertia_ratio=float(m.inertia_ratio[j]),
                       **{m.error_axis: float(m.error[i])})
    assert m.scenario(obs, i, j) == own
    want = simulate(own, n_points=m.n_points).metrics
    for name in METRIC_NAMES:
        got = m.metrics[obs][name][i, j]
        if name == "stable":
            assert bool(got) is want[name], (obs, i, j, name)
        else:
            np.testing.assert_allclose(got, want[name], rtol=1e-12, atol=1e-12,
                                       err_msg=f"{obs} cell ({i}, {j}) {name}")


@pytest.mark.parametrize("base", [Scenario(), Scenario(sample_time=0.05, err_Ks=0.3,
                                                       anti_windup=True, torque_limit=0.8)],
                         ids=["continuous", "sampled"])
def test_robustness_map_cells_equal_simulate(base):
    m = robustness_map(base, error_axis="err_Ks", n_ratio=3, n_error=2,
                       observers=("pi", "notch"))
    assert m.observers == ("pi", "notch") and m.valid.all()
    for obs in m.observers:
        for i, j in ((0, 0), (1, 2), (0, 1)):
            assert_cell_equals_simulate(m, obs, i, j, base)
    assert not np.array_equal(m.metrics["pi"]["iae"], m.metrics["notch"]["iae"])


def test_robustness_map_marks_columns_above_the_nyquist_frequency():
    """T = 0.9 s: the nominal ω_r(R0) = √((1 + R0)(1 + 1/R0)) (J = K_s = 1) exceeds
    π/T = 3.49 rad/s for small and large R0 (ω_r = 2 at R0 = 1): those columns are invalid,
    with the ScenarioError's message among the reasons; the valid cells equal simulate()."""
    T = 0.9
    base = Scenario(sample_time=T, backlash=0.0, t_end=60.0, disturbance_time=30.0)
    m = robustness_map(base, n_ratio=5, n_error=2, observers=("notch",))
    wr = np.sqrt((1 + m.inertia_ratio) * (1 + 1 / m.inertia_ratio))
    expect = wr * T < math.pi
    assert expect.any() and not expect.all()
    np.testing.assert_array_equal(m.valid, np.broadcast_to(expect, m.valid.shape))
    assert any("Nyquist" in r for r in m.invalid_reasons)
    for j in np.flatnonzero(expect):
        assert_cell_equals_simulate(m, "notch", 1, int(j), base)


# =============================================================== (9) the ScenarioError
@pytest.mark.parametrize("R0,J,Ks", [(0.2, 1.0, 4.0), (5.0, 2.0, 30.0)])
def test_notch_above_nyquist_is_a_scenario_error(R0, J, Ks):
    JM, JL = J / (1 + R0), J * R0 / (1 + R0)
    T_max = math.pi / math.sqrt(Ks * (1 / JM + 1 / JL))       # ω_r T < π
    kw = dict(observer="notch", inertia_ratio=R0, J_total=J, K_s=Ks)
    Scenario(**kw, sample_time=T_max * (1 - 1e-9))               # just below: accepted
    for T in (T_max * (1 + 1e-9), min(1.0, 2 * T_max)):
        with pytest.raises(ScenarioError, match="Nyquist") as info:
            Scenario(**kw, sample_time=T)
        assert info.value.fields == ("sample_time", "observer")
        with pytest.raises(ScenarioError) as info:
            Scenario(**kw).replace(sample_time=T)
        assert info.value.fields == ("sample_time", "observer")
        for other in ("fast", "slow", "pi"):                # only the notch has the limit
            Scenario(**{**kw, "observer": other}, sample_time=T)
    Scenario(**kw)                                            # continuous: no limit
