"""ClosedLoop against the same loops built block by block with control.interconnect."""
import functools
import math
import warnings

import control
import numpy as np
import pytest

import _reference as ref
from _reference import approx
from twomass import (ClosedLoop, DisturbanceObserver, Margins, TwoMassPlant, closed_loop,
                     design_fast, design_pi, design_slow)
from twomass.loops import LOOP_NAMES

KINDS = ["fast", "slow", "pi"]
R0S = [0.2, 1.0, 5.0]
ERRORS = {"e1": (0.1, 0.2, -0.1), "e2": (-0.1, -0.15, 0.2)}
J_TOTAL, K_S = 3.0, 7.0


def test_loop_names():
    assert LOOP_NAMES == ("ref_to_omega_M", "ref_to_omega_L", "load_to_omega_M", "load_to_omega_L",
                          "plant_observed", "plant_bare", "open_loop")


@functools.lru_cache(maxsize=None)
def case(kind, R0, err):
    """(design, twomass ClosedLoop, reference loops) for one configuration."""
    P = TwoMassPlant.normalized(R0, J_TOTAL, K_S)
    real = P.with_errors(*ERRORS[err]) if err else P
    if kind == "fast":
        d = design_fast(P)
        cl = closed_loop(d, real, fast_cutoff_ratio=20.0)
        # T_M = K u + (1-K) d̂, observer with the nominal J_M0 and ω_o = 20 ω_r (nominal)
        params = (d.K, 1.0 - d.K, P.J_M, 20.0 * P.omega_r)
    elif kind == "slow":
        d = design_slow(P)
        cl = closed_loop(d, real)
        params = (1.0, 1.0, d.r * P.J_M, d.omega_o)
    else:
        d = design_pi(P)
        cl = closed_loop(d, real)
        params = (1.0, 0.0, None, None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # unused outputs in the sub-interconnections
        loops = ref.loops(real, *params, d.Kp, d.KI)
    return d, cl, loops


def grid(R0):
    wa = TwoMassPlant.normalized(R0, J_TOTAL, K_S).omega_a
    return np.logspace(-2, 2, 161) * wa * 1.0137   # not exactly on ω_a, ω_r


@pytest.mark.parametrize("name", LOOP_NAMES)
@pytest.mark.parametrize("err", list(ERRORS))
@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("kind", KINDS)
def test_frequency_response_matches_interconnect(kind, R0, err, name):
    _, cl, loops = case(kind, R0, err)
    w = grid(R0)
    expected = ref.evaluate(loops[name], w)
    got = cl.frequency_response(w, names=[name])
    assert list(got) == [name]
    assert got[name].shape == w.shape
    np.testing.assert_allclose(got[name], expected, rtol=1e-10, atol=0)


@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("kind", KINDS)
def test_frequency_response_default_names_and_control_evaluation(kind, R0):
    _, cl, loops = case(kind, R0, "e1")
    w = grid(R0)[::8]
    fr = cl.frequency_response(w)
    assert tuple(fr) == LOOP_NAMES
    # python-control's own evaluation of the reference agrees with the linear solve
    for name in ("ref_to_omega_M", "plant_bare", "open_loop"):
        resp = control.frequency_response(loops[name], w)
        np.testing.assert_allclose(np.squeeze(resp.complex), ref.evaluate(loops[name], w),
                                   rtol=1e-9)
        np.testing.assert_allclose(fr[name], np.squeeze(resp.complex), rtol=1e-9)


@pytest.mark.parametrize("name", LOOP_NAMES)
@pytest.mark.parametrize("kind", KINDS)
def test_tf_is_python_control_and_matches(kind, name):
    _, cl, loops = case(kind, 1.0, "e1")
    G = cl.tf(name)
    assert isinstance(G, control.TransferFunction)
    w = grid(1.0)[::4]
    np.testing.assert_allclose(G(1j * w), ref.evaluate(loops[name], w), rtol=1e-9)


@pytest.mark.parametrize("bad", ["nope", "ref_to_omega", "", "OPEN_LOOP"])
def test_unknown_loop_name(bad):
    _, cl, _ = case("slow", 1.0, "e1")
    with pytest.raises(ValueError, match="unknown loop"):
        cl.tf(bad)
    with pytest.raises(ValueError, match="unknown loop"):
        cl.frequency_response([1.0], names=[bad])


@pytest.mark.parametrize("err", list(ERRORS) + [None])
@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("kind", KINDS)
def test_poles_are_interconnect_eigenvalues(kind, R0, err):
    _, cl, loops = case(kind, R0, err)
    eig = np.linalg.eigvals(loops["closed"].A)
    assert len(cl.poles) == len(eig) == {"fast": 5, "slow": 5, "pi": 4}[kind]
    assert ref.match_roots(cl.poles, eig, 1e-9)
    assert np.all(np.diff(cl.poles.real) >= 0)                      # sorted by real part
    assert cl.stable == bool(np.all(eig.real < 0))
    poly = ref.char_poly(loops["closed"])
    np.testing.assert_allclose(cl.characteristic_polynomial / cl.characteristic_polynomial[0], poly,
                               rtol=1e-8, atol=1e-10 * np.max(np.abs(poly)))
    np.testing.assert_allclose(cl.gamma, ref.indices(poly), rtol=1e-8)
    assert cl.tau == approx(poly[-2] / poly[-1], rel=1e-8)


@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("kind", KINDS)
def test_nominal_loops_are_stable(kind, R0):
    _, cl, _ = case(kind, R0, None)
    assert cl.stable


def test_unstable_loop_detected():
    # fast observer with K = 11 (R0 = 0.2) and a real motor inertia 20 % below nominal:
    # the observer loop's pole near -ω_o (1 - (1 - f)(1 - K)), f = 1.25, moves to the right
    P = TwoMassPlant.normalized(0.2)
    d = design_fast(P)
    real = P.with_errors(err_JM=-0.2)
    cl = closed_loop(d, real, fast_cutoff_ratio=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loops = ref.loops(real, d.K, 1 - d.K, P.J_M, 20 * P.omega_r, d.Kp, d.KI)
    eig = np.linalg.eigvals(loops["closed"].A)
    assert np.any(eig.real > 0)
    assert ref.match_roots(cl.poles, eig, 1e-9)
    assert cl.stable is False
    assert np.isnan(cl.gamma).any()          # a coefficient of Φ is not positive


def reference_gain_margin(Ltf, wa):
    """Python-control's gain margin, ignoring "crossings" that are poles or zeros of L.

    python-control also reports ω where L(jω) = 0 (the zeros ±jω_a, gm ~ 1e14), where
    L(jω) = ∞ (the undamped ±jω_r of the bare plant under plain PI, gm ~ 1e-15) and
    spurious points next to the double integrator at ω = 0; none is a -180° crossing.
    """
    gm, _, _, wpc, _, _ = control.stability_margins(Ltf, returnall=True)
    gm, wpc = np.atleast_1d(gm), np.atleast_1d(wpc)
    keep = np.isfinite(gm) & (gm < 1e6) & (gm > 1e-6) & (wpc > 1e-6 * wa)
    gm, wpc = gm[keep], wpc[keep]
    if not gm.size:
        return math.inf, math.nan
    k = int(np.argmin(np.abs(np.log(gm))))
    return float(gm[k]), float(wpc[k])


@pytest.mark.parametrize("err", list(ERRORS) + [None])
@pytest.mark.parametrize("R0", R0S)
@pytest.mark.parametrize("kind", KINDS)
def test_margins_against_stability_margins(kind, R0, err):
    _, cl, loops = case(kind, R0, err)
    m = cl.margins()
    assert isinstance(m, Margins)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Ltf = control.ss2tf(loops["open_loop"])
        _, pm, _, _, wgc, _ = control.stability_margins(Ltf)
    assert m.phase_margin == approx(pm, rel=1e-8)
    assert m.omega_phase == approx(wgc, rel=1e-8)
    wa = cl.plant.omega_a
    gm, wpc = reference_gain_margin(Ltf, wa)
    if math.isinf(gm):
        assert math.isinf(m.gain_margin) and math.isnan(m.omega_gain)
    else:
        assert m.gain_margin == approx(gm, rel=1e-8)
        assert m.omega_gain == approx(wpc, rel=1e-8)
    # and directly on the reference open loop
    L = ref.evaluate(loops["open_loop"], [m.omega_phase])[0]
    assert abs(L) == approx(1.0, rel=1e-9)
    pm_direct = (math.degrees(np.angle(L)) + 360.0) % 360.0 - 180.0     # in [-180, 180)
    assert pm_direct == approx(m.phase_margin, abs=1e-7)
    if math.isfinite(m.gain_margin):
        L = ref.evaluate(loops["open_loop"], [m.omega_gain])[0]
        assert L.real < 0 and abs(L.imag) <= 1e-9 * abs(L)
        assert 1.0 / abs(L) == approx(m.gain_margin, rel=1e-9)


def test_pi_margins_have_no_phase_crossover():
    _, cl, _ = case("pi", 1.0, None)
    m = cl.margins()
    assert math.isinf(m.gain_margin) and math.isnan(m.omega_gain)
    assert 0 < m.phase_margin < 90


def paper_eq15(q, Kp, KI):
    return np.array([q, Kp * (1 - q), 1 + KI * (1 - q), Kp * (1 - q), KI * (1 - q)])


@pytest.mark.parametrize("R0, J, Ks", [(0.2, 1.0, 1.0), (1.0, 1.0, 1.0), (2.0, 5.0, 80.0),
                                       (5.0, 1e-2, 3e2), (20.0, 1e2, 1e-1)])
def test_fast_ideal_observer_reproduces_eq_15(R0, J, Ks):
    P = TwoMassPlant.normalized(R0, J, Ks)
    d = design_fast(P)
    cl = closed_loop(d, fast_cutoff_ratio=math.inf)
    assert cl.observer.ideal
    phi = cl.characteristic_polynomial
    assert len(phi) == 5
    wa = P.omega_a
    # Φ(ω_a σ) as a polynomial in σ, compared with eq. (15) up to a constant factor
    scaled = phi * wa ** (4 - np.arange(5))
    target = paper_eq15(5 / 16, 10 * math.sqrt(2) / 11, 4 / 11)
    np.testing.assert_allclose(scaled / scaled[-1], target / target[-1], rtol=1e-10)
    np.testing.assert_allclose(cl.gamma, [2.5, 2.0, 2.0], rtol=1e-10)
    assert cl.tau == approx(5 * math.sqrt(2) / 2 / wa, rel=1e-10)
    assert ref.match_roots(cl.poles, d.poles, 1e-9)


@pytest.mark.parametrize("name", LOOP_NAMES)
def test_fast_ideal_observer_on_real_plant_is_virtual_inertia(name):
    # ω_o = ∞: T_M = u - (1-K)/K J_M0 s ω_M, i.e. motor inertia J_M + (1-K)/K J_M0, input u
    P = TwoMassPlant.normalized(1.5, 2.0, 9.0)
    d = design_fast(P)
    real = P.with_errors(0.1, 0.2, -0.1)
    cl = closed_loop(d, real, fast_cutoff_ratio=math.inf)
    virtual = TwoMassPlant(real.J_M + (1 - d.K) / d.K * P.J_M, real.J_L, real.K_s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loops = ref.loops(virtual, 1.0, 0.0, None, None, d.Kp, d.KI)
        bare = ref.plant_ss(real.J_M, real.J_L, real.K_s)[0, 0]
    w = grid(1.5)
    expected = ref.evaluate(bare if name == "plant_bare" else loops[name], w)
    np.testing.assert_allclose(cl.frequency_response(w, [name])[name], expected, rtol=1e-10)
    if name == "ref_to_omega_M":
        assert ref.match_roots(cl.poles, np.linalg.eigvals(loops["closed"].A), 1e-9)


def test_fast_finite_cutoff_approaches_ideal():
    P = TwoMassPlant.normalized(1.0)
    d = design_fast(P)
    far = closed_loop(d, fast_cutoff_ratio=1e5).poles
    slow4 = far[np.argsort(np.abs(far))][:4]       # drop the observer pole near -ω_o
    assert ref.match_roots(slow4, d.poles, 1e-3)


def test_closed_loop_defaults_and_validation():
    P = TwoMassPlant.normalized(1.0, 2.0, 3.0)
    d = design_slow(P)
    cl = closed_loop(d)
    assert cl.plant == P and cl.Kp == d.Kp and cl.KI == d.KI
    assert cl.observer == d.observer()
    f = design_fast(P)
    assert closed_loop(f).observer.omega_o == approx(20.0 * P.omega_r, rel=1e-15)
    assert closed_loop(f, fast_cutoff_ratio=7.0).observer.omega_o == approx(7.0 * P.omega_r)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="fast_cutoff_ratio"):
            closed_loop(f, fast_cutoff_ratio=bad)
    # ignored for the other designs
    assert closed_loop(d, fast_cutoff_ratio=-1.0).observer == d.observer()


def test_closed_loop_direct_construction():
    P = TwoMassPlant(0.4, 0.6, 5.0)
    ob = DisturbanceObserver(1.0, 1.0, 0.8, 2.0)
    cl = ClosedLoop(P, 1.2, 0.7, ob)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loops = ref.loops(P, 1.0, 1.0, 0.8, 2.0, 1.2, 0.7)
    w = np.logspace(-1, 2, 50)
    for name in ("ref_to_omega_M", "ref_to_omega_L", "load_to_omega_M", "open_loop"):
        np.testing.assert_allclose(cl.frequency_response(w, [name])[name],
                                   ref.evaluate(loops[name], w), rtol=1e-10)
