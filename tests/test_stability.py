"""The Nyquist count and the stable gain range (twomass.stability), against independent tools.

* Analytic loops (Routh-Hurwitz by hand): L = 1/(s(s+1)(s+2)) is stable for 0 < k < 6, with
  its phase crossover at ω = √2; L = (s+1)/(s(s-1)) (one unstable open-loop pole) for k > 1,
  its crossover at ω = 1.
* The paper's loops: the closed-loop poles of python-control's ``feedback(k L, 1)`` on both
  sides of every bound of the stable range; the encirclements against python-control's
  ``nyquist_response(...).count`` (continuous), and for the sampled loops against the
  argument principle on a circle |z| = ρ just outside the unit circle (python-control's
  discrete count mishandles the double pole at z = 1: it says -2 where P - Z = 0 at T = 0.05 s,
  R0 = 1, with two closed-loop poles outside the unit circle confirmed by ``feedback``).
"""
from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest

import twomass as tm
from twomass.loops import ClosedLoop
from twomass.stability import loop_stability, torque_shortfall


class _Analytic:
    """A continuous loop given by its open loop N/D, with ClosedLoop's own root finders."""

    sample_time = 0.0
    crossovers = ClosedLoop.crossovers
    margins = ClosedLoop.margins
    _open_loop_at = ClosedLoop._open_loop_at
    _get = ClosedLoop._get
    frequency_response = ClosedLoop.frequency_response
    open_loop_poles = ClosedLoop.open_loop_poles
    poles_with_gain = ClosedLoop.poles_with_gain

    def __init__(self, num, den):
        self.polynomials = {"open_loop": (np.array(num, float), np.array(den, float))}

    @property
    def poles(self):
        return self.poles_with_gain(1.0)


def test_type_one_third_order_loop_is_stable_below_gain_six():
    # s(s+1)(s+2) + k = s^3 + 3 s^2 + 2 s + k: Routh needs 3·2 > k > 0; at k = 6 the poles
    # are ±j√2 (L(j√2) = 1/(j√2 (1 + j√2)(2 + j√2)) = -1/6).
    st = loop_stability(_Analytic([1.0], [1.0, 3.0, 2.0, 0.0]))
    assert (st.open_loop_unstable, st.open_loop_marginal, st.closed_loop_unstable) == (0, 1, 0)
    assert st.gain_low == 0.0 and st.gain_high == pytest.approx(6.0, rel=1e-12)
    assert st.critical_frequencies == pytest.approx([math.sqrt(2.0)], rel=1e-12)
    assert st.stable_gains == ((0.0, pytest.approx(6.0, rel=1e-12)),)
    assert st.stable and not st.conditionally_stable and st.encirclements == 0
    assert st.summary().endswith("Stable while the loop gain stays below ×6 (the gain margin).")


def test_open_loop_unstable_pole_needs_gain_above_one():
    # s(s-1) + c(s+1) = s^2 + (c-1) s + c: stable exactly for c > 1; at c = 1 the poles are ±j
    # (L(j) = (1+j)/(j(j-1)) = -1). With L = 2(s+1)/(s(s-1)), c = 2k: stable for k > 1/2.
    # One open-loop pole at s = 1: N must be 1 counter-clockwise.
    st = loop_stability(_Analytic([2.0, 2.0], [1.0, -1.0, 0.0]))
    assert (st.open_loop_unstable, st.closed_loop_unstable) == (1, 0)
    assert st.gain_low == pytest.approx(0.5, rel=1e-12) and math.isinf(st.gain_high)
    assert st.critical_frequencies == pytest.approx([1.0], rel=1e-12)
    assert st.conditionally_stable and st.encirclements == st.encirclements_needed == 1
    assert "must circle −1 once counter-clockwise; it does." in st.summary()
    # a quarter of that loop (c = 1/2 < 1) is unstable, and stable again from k = 2
    half = loop_stability(_Analytic([0.5, 0.5], [1.0, -1.0, 0.0]))
    assert not half.stable and math.isnan(half.gain_low)
    assert half.stable_gains == ((pytest.approx(2.0, rel=1e-12), math.inf),)
    assert half.closed_loop_unstable == 2 and half.encirclements == -1
    assert "Stable only for loop gains from ×2 to ×∞." in half.summary()


CASES = [dict(), dict(inertia_ratio=0.2), dict(inertia_ratio=5.0), dict(err_JL=-0.5),
         dict(sample_time=0.01), dict(sample_time=0.05), dict(inertia_ratio=0.2, sample_time=0.01),
         dict(inertia_ratio=5.0, sample_time=0.1)]


def _loop(kw, observer):
    return tm.sampled.discrete_or_continuous(tm.Scenario(observer=observer, **kw))


def _unstable_poles(L, k):
    """Closed-loop poles of feedback(k L, 1) outside the stable region (python-control)."""
    p = control.feedback(k * L, 1).poles()
    return int(np.sum(np.abs(p) > 1.0 + 1e-12)) if L.dt else int(np.sum(p.real > 0.0))


@pytest.mark.parametrize("observer", ["fast", "slow"])
@pytest.mark.parametrize("kw", CASES, ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items())
                         or "default")
def test_gain_range_against_feedback_poles(kw, observer):
    loop = _loop(kw, observer)
    st = loop_stability(loop)
    L = loop.ss("open_loop") if loop.sample_time else loop.tf("open_loop")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert st.closed_loop_unstable == _unstable_poles(L, 1.0)
        assert st.stable == (_unstable_poles(L, 1.0) == 0) == loop.stable
        # every bound of every stable interval: stable just inside, unstable just outside
        # (1e-3 relative: far beyond the ~1e-10 to which the crossings are found)
        for a, b in st.stable_gains:
            inside = [a * 1.001 if a > 0 else None, b / 1.001 if math.isfinite(b) else None]
            outside = [a / 1.001 if a > 0 else None, b * 1.001 if math.isfinite(b) else None]
            assert all(_unstable_poles(L, k) == 0 for k in inside if k is not None)
            assert all(_unstable_poles(L, k) > 0 for k in outside if k is not None)
        if not st.stable_gains:
            assert all(_unstable_poles(L, k) > 0 for k in (0.01, 0.1, 1.0, 10.0, 100.0))
    if st.stable:
        assert st.gain_low < 1.0 < st.gain_high
        assert (st.gain_low, st.gain_high) in st.stable_gains
    else:
        assert math.isnan(st.gain_low) and math.isnan(st.gain_high)


@pytest.mark.parametrize("observer", ["fast", "slow"])
@pytest.mark.parametrize("kw", [kw for kw in CASES if "sample_time" not in kw],
                         ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()) or "default")
def test_encirclements_against_python_control_nyquist(kw, observer):
    loop = _loop(kw, observer)
    st = loop_stability(loop)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        count = control.nyquist_response(loop.tf("open_loop")).count   # clockwise: Z - P
    assert st.encirclements == -count
    assert st.encirclements == st.open_loop_unstable - st.closed_loop_unstable


def _winding_outside_unit_circle(ss, rho):
    """Counter-clockwise turns of 1 + L(z) about 0 for z on |z| = rho, counter-clockwise:
    the zeros minus the poles of 1 + L inside the circle (the argument principle), i.e. the
    open loop's poles outside it minus the closed loop's (both have the same count in all)."""
    theta = np.linspace(0.0, 2.0 * np.pi, 400_001)
    z = rho * np.exp(1j * theta)
    A, B, C, D = (np.asarray(m) for m in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    resolvent = np.linalg.solve(z[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (z.size, n, 1)))
    one_plus_L = 1.0 + (C @ resolvent)[:, 0, 0] + D[0, 0]
    angle = np.unwrap(np.angle(one_plus_L))
    return (angle[-1] - angle[0]) / (2.0 * np.pi)


@pytest.mark.parametrize("observer", ["fast", "slow"])
@pytest.mark.parametrize("kw", [kw for kw in CASES if "sample_time" in kw],
                         ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()))
def test_sampled_encirclements_by_the_argument_principle(kw, observer):
    loop = _loop(kw, observer)
    st = loop_stability(loop)
    ss = loop.ss("open_loop")
    rho = 1.0 + 1e-4          # outside the integrators at z = 1, inside every other pole's ring
    for p in np.concatenate([ss.poles(), control.feedback(ss, 1).poles()]):
        assert abs(abs(p) - 1.0) < 1e-9 or abs(abs(p) - rho) > 5e-5
    turns = _winding_outside_unit_circle(ss, rho)
    assert turns == pytest.approx(round(turns), abs=1e-3)
    assert st.encirclements == round(turns)


def test_paper_default_fast_loop_is_conditionally_stable_at_its_gain_margin():
    # the classical gain margin 0.0161 of the default fast loop is the lower bound of the
    # stable range (python-control's stability_margins finds the same phase crossover)
    loop = tm.Scenario().loop()
    st = loop_stability(loop)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm_all, *_ = control.stability_margins(loop.tf("open_loop"), returnall=True)
    assert st.gain_low == pytest.approx(min(gm_all), rel=1e-9)
    assert st.gain_low == pytest.approx(loop.margins().gain_margin, rel=1e-12)
    assert st.conditionally_stable and math.isinf(st.gain_high)
    assert (st.open_loop_unstable, st.encirclements) == (2, 2)


def test_sampled_loop_with_comfortable_margins_is_unstable_and_says_why():
    # the case: GM 18.8 dB, PM 66.9° and yet two closed-loop poles outside the circle
    loop = tm.sampled_loop(tm.Scenario(inertia_ratio=0.2, sample_time=0.01))
    st = loop_stability(loop)
    m = loop.margins()
    assert 20 * math.log10(m.gain_margin) == pytest.approx(18.82, abs=0.01)
    assert not st.stable and not loop.stable
    assert (st.open_loop_unstable, st.closed_loop_unstable, st.encirclements) == (2, 2, 0)
    assert "Closed loop: 2 unstable poles" in st.summary()
    assert "it does not circle it" in st.summary()


@pytest.mark.parametrize("limit, load, short", [(0.5, 0.5, True), (0.4, -0.5, True),
                                                (0.51, 0.5, False), (math.inf, 0.5, False),
                                                (0.1, 0.0, False)])
def test_torque_shortfall(limit, load, short):
    text = torque_shortfall(tm.Scenario(torque_limit=limit, disturbance_step=load))
    assert bool(text) == short
    if short:
        assert "cannot out-torque the load" in text and f"{limit:.3g} N m" in text


def test_shortfall_is_why_the_speed_does_not_recover():
    # the simulation agrees: after the load step the drive's momentum J_M ω_M + J_L ω_L has
    # the derivative T_M - T_L <= 0 (eqs. 1, 2 summed: the shaft torque cancels), so with the
    # limit equal to the load step it never grows again and ω_L never gets back to ω_ref
    s = tm.Scenario(torque_limit=0.5, disturbance_step=0.5, backlash=0.0)
    r = tm.simulate(s)
    P = s.real_plant()
    momentum = P.J_M * r.omega_M + P.J_L * r.omega_L
    after = r.t >= s.disturbance_time
    assert np.all(np.diff(momentum[after]) <= 1e-12)
    assert math.isinf(r.metrics["recovery_time"])
    assert np.max(r.omega_L[r.t > s.disturbance_time + 1.0]) < 0.98 * s.ref_step
