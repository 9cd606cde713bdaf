"""Accuracy of twomass.simulate against independent references.

* tests/reference_model.py: the nonlinear model written directly as a Python
  right-hand side, integrated by scipy's solve_ivp (DOP853, rtol 1e-13, atol 1e-14,
  split at the load step; LSODA/Radau for the stiff cases);
* python-control step responses of the real linear closed loop (no backlash, no limit);
* a plain-Python sampled controller (reference_model.sampled_reference) for
  ``sample_time > 0``.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import twomass
from twomass import Scenario, simulate

from reference_model import make_rhs, max_error, reference
from reference_model import sampled_reference as _sampled_reference

STIFF = dict(method="LSODA", rtol=1e-12, atol=1e-13)


def _all_finite(r):
    return all(np.all(np.isfinite(getattr(r, c)))
               for c in ("omega_M", "omega_L", "T_M", "T_s", "T_L", "d_hat"))


def _reference_until(s, t_grid, **kw):
    """Reference (ω_M, ω_L) on t_grid, which may stop before t_end."""
    t_last = float(t_grid[-1])
    if t_last < s.disturbance_time:
        short = s.replace(t_end=t_last, disturbance_time=t_last)
    else:
        short = s.replace(t_end=t_last)
    return reference(short, t_grid, **kw)


def _divergence_event_time(s, threshold, t_max):
    """First time the reference state leaves max|x| < threshold (nan if it never does)."""
    rhs, _ = make_rhs(s)

    def event(t, x, T_L):
        return float(np.max(np.abs(x))) - threshold

    event.terminal = True
    x0, T_L = np.zeros(5), 0.0
    pieces = [(0.0, min(s.disturbance_time, t_max), 0.0)]
    if t_max > s.disturbance_time:
        pieces.append((s.disturbance_time, t_max, s.disturbance_step))
    for t0, t1, T_L in pieces:
        if t1 <= t0:
            continue
        sol = solve_ivp(rhs, (t0, t1), x0, method="LSODA", rtol=1e-10, atol=1e-12,
                        events=event, args=(T_L,))
        if sol.t_events[0].size:
            return float(sol.t_events[0][0])
        x0 = sol.y[:, -1]
    return math.nan


# ------------------------------------------------------------ (a) paper conditions
@pytest.mark.parametrize("observer", ["fast", "slow"])
@pytest.mark.parametrize("inertia_ratio", [0.2, 1.0, 2.0, 5.0])
def test_paper_conditions_match_reference(observer, inertia_ratio):
    s = Scenario(observer=observer, inertia_ratio=inertia_ratio)
    r = simulate(s)
    assert r.diverged_at == math.inf
    assert _all_finite(r)
    err = max_error(s, r)
    assert err <= 1e-5
    assert err <= 1e-6          # regression guard: the engine achieves ~1e-8


@pytest.mark.parametrize("observer", ["fast", "slow"])
def test_shaft_twist_matches_reference(observer):
    """The recorded twist θ is the reference's third state (θ' = ω_M − ω_L) to the speeds'
    accuracy: the same integrator step carries all three states. With the default backlash
    b = 0.01 the twist crosses ±b, where T_s = K_s dz(θ, b) switches: both sides are checked
    (|θ| < b with T_s = 0, |θ| > b with T_s = K_s (θ ∓ b))."""
    s = Scenario(observer=observer)
    r = simulate(s)
    ref = reference(s, r.t, states=3)
    assert np.max(np.abs(r.theta - ref[2])) <= 1e-6
    K_s, b = s.real_plant().K_s, s.backlash
    inside = np.abs(r.theta) < b
    assert inside.any() and (~inside).any()
    assert np.all(r.T_s[inside] == 0.0)
    out = ~inside
    assert np.allclose(r.T_s[out], K_s * (r.theta[out] - np.sign(r.theta[out]) * b),
                       rtol=0, atol=1e-12)


def test_paper_default_signals_consistent():
    """The recorded channels obey the model's algebraic relations."""
    s = Scenario()
    r = simulate(s)
    assert r.t[0] == 0.0 and r.t[-1] == s.t_end and r.t.size == 2001
    assert np.all(r.omega_ref == s.ref_step)
    assert np.all(np.abs(r.T_M) <= s.torque_limit * (1 + 1e-12))
    assert np.all(r.T_L[r.t < s.disturbance_time] == 0.0)
    assert np.all(r.T_L[r.t > s.disturbance_time] == s.disturbance_step)
    # shaft torque: K_s dz(θ) with θ = ∫(ω_M - ω_L); dz is zero inside the backlash
    assert np.any(r.T_s == 0.0) and np.any(r.T_s != 0.0)
    # in steady state before the load step the torques are (nearly) zero, after it they carry
    # the load: T_M ≈ T_s ≈ T_L
    late = (r.t > 45.0)
    assert np.allclose(r.T_s[late], s.disturbance_step, atol=0.05)
    assert np.allclose(r.T_M[late], s.disturbance_step, atol=0.05)
    # the observer estimates the load in steady state
    assert np.allclose(r.d_hat[late], s.disturbance_step, atol=0.1)


# ------------------------------------------------------------ (b) randomized scenarios
def _random_scenarios(n=25, seed=20240611):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        R = float(np.exp(rng.uniform(math.log(0.05), math.log(20.0))))
        obs = str(rng.choice(["fast", "slow", "pi"]))
        e = rng.uniform(-0.5, 0.5, 3)
        lim = float(rng.uniform(0.5, 3.0)) if rng.random() < 0.75 else math.inf
        out.append(Scenario(inertia_ratio=R, observer=obs, err_JM=float(e[0]),
                            err_JL=float(e[1]), err_Ks=float(e[2]),
                            backlash=float(rng.uniform(0.0, 0.05)), torque_limit=lim,
                            anti_windup=bool(rng.random() < 0.5)))
    return out


RANDOM = _random_scenarios()


@pytest.mark.slow                  # a high-accuracy reference solution per case
@pytest.mark.parametrize("k", range(len(RANDOM)))
def test_random_scenarios_match_reference(k):
    s = RANDOM[k]
    r = simulate(s)
    if r.diverged_at == math.inf:
        assert _all_finite(r)
        assert max_error(s, r) <= 1e-4
    else:
        # a diverging run must come from a linearly unstable loop ...
        assert not s.loop().stable
        assert r.metrics["stable"] is False
        # ... the arrays are NaN from the divergence on ...
        after = r.t > r.diverged_at
        assert np.all(np.isnan(r.omega_L[after]))
        # ... and up to it the engine follows the reference
        before = r.t < r.diverged_at
        assert before.sum() >= 2
        # (relative: the states grow to ~1e8 just before the divergence time)
        ref = _reference_until(s, r.t[before], **STIFF)
        err = max(np.max(np.abs(ref[0] - r.omega_M[before]) / (1 + np.abs(ref[0]))),
                  np.max(np.abs(ref[1] - r.omega_L[before]) / (1 + np.abs(ref[1]))))
        assert err <= 1e-4


def test_random_set_is_diverse():
    obs = {s.observer for s in RANDOM}
    assert obs == {"fast", "slow", "pi"}
    assert any(math.isinf(s.torque_limit) for s in RANDOM)
    assert any(s.anti_windup for s in RANDOM) and not all(s.anti_windup for s in RANDOM)


# ------------------------------------------------------------ (c) stiff extremes
STIFF_STABLE = [
    dict(fast_cutoff_ratio=200.0, err_JM=0.5, err_JL=0.0, err_Ks=0.0),
    dict(fast_cutoff_ratio=200.0, err_JM=0.5, err_JL=0.5, err_Ks=-0.5),
    dict(fast_cutoff_ratio=200.0, err_JM=0.5, err_JL=-0.5, err_Ks=0.5),   # max Re -0.013
    dict(fast_cutoff_ratio=200.0, err_JM=0.0, err_JL=0.5, err_Ks=-0.5),
    dict(fast_cutoff_ratio=20.0, err_JM=0.5, err_JL=0.0, err_Ks=0.0),
    dict(fast_cutoff_ratio=20.0, err_JM=0.5, err_JL=-0.5, err_Ks=0.5),
]


@pytest.mark.slow                  # a high-accuracy reference solution per case
@pytest.mark.parametrize("kw", STIFF_STABLE)
def test_stiff_linear_extremes(kw):
    """R0 = 0.05 with a fast observer: eigenvalues down to -1.4e4 rad/s against a 0.025 s grid
    (an explicit fixed step of that size would be unstable by a factor ~350)."""
    s = Scenario(inertia_ratio=0.05, observer="fast", backlash=0.0, torque_limit=math.inf, **kw)
    loop = s.loop()
    assert loop.stable
    h = s.t_end / 2000
    assert -loop.poles.real.min() * h > 10.0     # explicit RK4 is stable only below ~2.8
    r = simulate(s)
    assert r.diverged_at == math.inf
    assert _all_finite(r)
    ref = reference(s, r.t, **STIFF)
    err = max(np.max(np.abs(ref[0] - r.omega_M)), np.max(np.abs(ref[1] - r.omega_L)))
    assert err <= 1e-5
    # the flag computed from the reference trajectory is the engine's flag
    ref_flag = twomass.compute_metrics(r.t, ref[1], ref[0], np.zeros_like(r.t),
                                       ref_step=s.ref_step, disturbance_step=s.disturbance_step,
                                       disturbance_time=s.disturbance_time)["stable"]
    assert r.metrics["stable"] == ref_flag
    if loop.poles.real.max() < -0.05:
        assert r.metrics["stable"] is True


@pytest.mark.slow                  # a high-accuracy reference solution per case
@pytest.mark.parametrize("kw", [
    dict(fast_cutoff_ratio=200.0, err_JM=0.5),
    dict(fast_cutoff_ratio=200.0, err_JM=0.5, err_JL=0.5, err_Ks=-0.5),
    dict(fast_cutoff_ratio=200.0, err_JM=0.0),
    dict(fast_cutoff_ratio=200.0, err_JM=0.5, anti_windup=True),
    dict(fast_cutoff_ratio=20.0, err_JM=0.5, anti_windup=True),
])
def test_stiff_nonlinear_extremes(kw):
    """Same stiff plant with the paper's backlash and torque limit."""
    s = Scenario(inertia_ratio=0.05, observer="fast", **kw)
    r = simulate(s)
    assert r.diverged_at == math.inf and _all_finite(r)
    assert max_error(s, r, **STIFF) <= 1e-5
    assert r.metrics["stable"] is True


@pytest.mark.parametrize("fc", [20.0, 200.0])
@pytest.mark.parametrize("errs", [(-0.5, 0.0, 0.0), (-0.5, 0.5, -0.5)])
def test_stiff_unstable_extremes_diverge_like_reference(fc, errs):
    """J_M 50 % smaller than modelled with a fast observer: poles at +4e3 / +4e4 rad/s."""
    s = Scenario(inertia_ratio=0.05, observer="fast", fast_cutoff_ratio=fc, backlash=0.0,
                 torque_limit=math.inf, err_JM=errs[0], err_JL=errs[1], err_Ks=errs[2])
    loop = s.loop()
    assert not loop.stable and loop.poles.real.max() > 1e3
    r = simulate(s)
    h = s.t_end / 2000
    assert r.diverged_at < math.inf
    assert r.metrics["stable"] is False
    threshold = 1e8 * (1 + abs(s.ref_step) + abs(s.disturbance_step))
    t_star = _divergence_event_time(s, threshold, r.diverged_at + h)
    assert r.diverged_at - h - 1e-12 <= t_star <= r.diverged_at + 1e-12


@pytest.mark.slow                  # a high-accuracy reference solution per case
@pytest.mark.parametrize("errs", [(-0.5, -0.5, 0.0), (-0.5, 0.0, 0.5)])
def test_moderately_unstable_divergence_time(errs):
    """R0 = 1, fast observer, J_M -50 %: max Re ~ +0.73 / +0.99 rad/s; the divergence time is
    the grid point at which the reference state first exceeds the engine's bound."""
    s = Scenario(inertia_ratio=1.0, observer="fast", backlash=0.0, torque_limit=math.inf,
                 err_JM=errs[0], err_JL=errs[1], err_Ks=errs[2])
    assert 0.5 < s.loop().poles.real.max() < 1.5
    r = simulate(s)
    h = s.t_end / 2000
    assert 5.0 < r.diverged_at < s.t_end
    threshold = 1e8 * (1 + abs(s.ref_step) + abs(s.disturbance_step))
    t_star = _divergence_event_time(s, threshold, r.diverged_at + h)
    assert r.diverged_at - h - 1e-9 <= t_star <= r.diverged_at + 1e-9
    before = r.t < r.diverged_at - 2.0            # |x| < 2.5e8 / e^1.5 there
    ref = _reference_until(s, r.t[before])
    rel = np.max(np.abs(ref[1] - r.omega_L[before]) / (1 + np.abs(ref[1])))
    assert rel <= 1e-6


# Bounded torque keeps every state bounded on a finite horizon: |ω| <= T_max t / J, x_I and z
# are integrals / low-pass filters of bounded signals.  A divergence to 2.5e8 is impossible.
SPURIOUS_DIVERGENCE = [
    Scenario(inertia_ratio=0.05, observer="fast", err_JM=-0.5, err_JL=-0.5, err_Ks=-0.5,
             anti_windup=True),
    Scenario(inertia_ratio=0.05, observer="fast", err_JM=-0.5, err_JL=-0.5, err_Ks=-0.5),
]


@pytest.mark.parametrize("s", SPURIOUS_DIVERGENCE)
def test_reference_of_limited_unstable_loop_stays_bounded(s):
    rhs, _ = make_rhs(s)
    sol = solve_ivp(rhs, (0.0, 3.0), np.zeros(5), method="Radau", rtol=1e-9, atol=1e-11,
                    args=(0.0,))
    assert sol.success
    assert np.max(np.abs(sol.y)) < 1e3
    # the engine agrees with the reference up to where it claims divergence
    r = simulate(s)
    before = r.t < min(r.diverged_at, 3.0)
    ref = _reference_until(s, r.t[before], **STIFF)
    assert np.max(np.abs(ref[0] - r.omega_M[before])) <= 1e-6


# Cause: T_cmd runs from +1.2 to -1.2 through the linear region (unstable pole at +3.9e3 rad/s)
# in 1.5 ms inside one 25 ms step.  Over the rest of the step the lower-limit switching
# function grows from -2.4 to +1.4e21; the Illinois regula falsi in _advance does not converge
# in its 60 iterations (lo = 1.4e-5 s, root 1.49e-3 s) and the bracket end hi = end of step is
# accepted as the event time, so the unlimited linear flow is applied over the whole
# step: |x| = 3e19.
@pytest.mark.parametrize("s", SPURIOUS_DIVERGENCE)
def test_torque_limited_loop_never_diverges(s):
    r = simulate(s)
    assert r.diverged_at == math.inf


# Two switching functions changing sign in the same internal step. _advance once refined only
# the first bracketed one (the dead zone has the lower index), so the limiter crossing that came
# first was lost, and since events are only ever ≤0 → >0 transitions the limiter mode was never
# corrected; it now locates every bracketed root and takes the earliest (0c92cc5).
MISSED_SWITCH = [
    # stuck at T_M = +1.2 from t = 1.2012 s on (T_cmd leaves the limit at 1.2012 s, the shaft
    # enters the backlash at 1.2075 s, both inside the step [1.2, 1.225])
    Scenario(inertia_ratio=0.1, observer="fast", err_JM=0.0, err_JL=0.0, err_Ks=0.5),
    Scenario(inertia_ratio=0.05, observer="slow", err_JM=0.0, err_JL=-0.5, err_Ks=0.0),
]


@pytest.mark.parametrize("s", MISSED_SWITCH)
def test_missed_limiter_switch(s):
    r = simulate(s)
    assert max_error(s, r, **STIFF) <= 1e-4


def test_missed_limiter_switch_resolves_on_a_finer_grid():
    """The same scenario is right with 10x finer steps (the two events fall in different
    steps): evidence that the model, not the reference, is fine."""
    s = MISSED_SWITCH[0]
    r = simulate(s, n_points=20001)
    ref = reference(s, r.t[::10], **STIFF)
    assert np.max(np.abs(ref[1] - r.omega_L[::10])) <= 1e-5


def test_applied_torque_within_limit():
    s = Scenario(inertia_ratio=1.0, observer="fast", err_JM=-0.5, err_JL=0.0, err_Ks=0.0)
    r = simulate(s)
    assert np.all(np.abs(r.T_M[np.isfinite(r.T_M)]) <= s.torque_limit * (1 + 1e-12))


# ------------------------------------------------------------ (d) linear case vs python-control
def _linear_response(s, t, out="omega_L"):
    loop = s.loop()
    y = control.forced_response(loop.tf(f"ref_to_{out}"), T=t,
                                U=np.full_like(t, s.ref_step)).outputs
    m = t >= s.disturbance_time
    y = np.array(y, dtype=float)
    y[m] += control.forced_response(loop.tf(f"load_to_{out}"), T=t[m] - s.disturbance_time,
                                    U=np.full(m.sum(), s.disturbance_step)).outputs
    return y


@pytest.mark.slow                  # python-control's linear response per case
@pytest.mark.parametrize("observer", ["fast", "slow", "pi"])
@pytest.mark.parametrize("inertia_ratio", [0.05, 0.2, 1.0, 5.0, 20.0])
def test_linear_case_equals_python_control(observer, inertia_ratio):
    s = Scenario(observer=observer, inertia_ratio=inertia_ratio, backlash=0.0,
                 torque_limit=math.inf)
    assert s.loop().stable
    r = simulate(s)
    assert np.max(np.abs(_linear_response(s, r.t, "omega_L") - r.omega_L)) <= 1e-6
    assert np.max(np.abs(_linear_response(s, r.t, "omega_M") - r.omega_M)) <= 1e-6


def test_linear_case_off_grid_load_step_and_other_signals():
    s = Scenario(observer="slow", inertia_ratio=2.0, backlash=0.0, torque_limit=math.inf,
                 ref_step=-3.0, disturbance_step=-1.5, disturbance_time=17.31, t_end=40.0,
                 err_JM=-0.3, err_JL=0.4, err_Ks=0.2)
    r = simulate(s)
    loop = s.loop()
    t = r.t
    dt = t[1] - t[0]                                   # 0.02 s; the load step is mid-interval
    y = control.forced_response(loop.tf("ref_to_omega_L"), T=t, U=np.full_like(t, -3.0)).outputs
    m = t >= s.disturbance_time
    # exact step at 17.31 s: simulate the load response on a grid of dt/2 from the step on;
    # its odd points are the output grid points after the step
    n = 2 * m.sum()
    tt = np.arange(n) * (dt / 2)
    assert np.allclose(tt[1::2], t[m] - s.disturbance_time, rtol=0, atol=1e-9)
    yl = control.forced_response(loop.tf("load_to_omega_L"), T=tt, U=np.full(n, -1.5)).outputs
    y = np.array(y, dtype=float)
    y[m] += yl[1::2]
    assert np.max(np.abs(y - r.omega_L)) <= 1e-6


# ------------------------------------------------------------ (e) sampled controller
def _max_diff(ref, r):
    return max(np.max(np.abs(ref[0] - r.omega_M)), np.max(np.abs(ref[1] - r.omega_L)))


@pytest.mark.parametrize("observer", ["fast", "slow"])
def test_sampled_converges_to_continuous(observer):
    s = Scenario(observer=observer)
    cont = simulate(s)
    errs = []
    for Ts in (0.01, 0.001):
        r = simulate(s.replace(sample_time=Ts))
        assert r.diverged_at == math.inf
        errs.append(max(np.max(np.abs(r.omega_L - cont.omega_L)),
                        np.max(np.abs(r.omega_M - cont.omega_M))))
    assert errs[1] < errs[0]
    assert 5.0 < errs[0] / errs[1] < 20.0          # first order in Ts
    assert errs[1] < 1e-2


# ref_step = 0 makes e_0 = T_0 = 0, so the very first sample does not change x_I or z:
# these cases test the hold, PI, observer and load-step logic independently of how the
# first sample is treated (test_sampled_first_sample_updates_states checks that one).
SAMPLED_CASES = [
    dict(),
    dict(disturbance_time=25.013),                      # load step between samples
    dict(torque_limit=0.6),
    dict(torque_limit=0.6, anti_windup=True),
    dict(observer="slow", torque_limit=0.6),
    dict(observer="pi"),
    dict(observer="slow", backlash=0.0, torque_limit=math.inf, disturbance_step=-1.0),
]


@pytest.mark.slow                  # a high-accuracy reference solution per case
@pytest.mark.parametrize("kw", SAMPLED_CASES)
def test_sampled_matches_independent_implementation(kw):
    s = Scenario(sample_time=0.05, ref_step=0.0, **kw)
    r = simulate(s)
    assert r.diverged_at == math.inf
    assert _max_diff(_sampled_reference(s, r.t), r) <= 1e-6
    # T_M is held over each 0.05 s period: the output point in mid-period (t = (k+½) Ts) and
    # the following one at the next sample instant may differ only by the new sample (the
    # grid point at a sample instant may be recorded just before or just after the update,
    # the sample instants being accumulated as t += Ts)
    spacing = s.t_end / (r.t.size - 1)
    assert int(round(s.sample_time / spacing)) == 2
    mid, at = r.T_M[1::2], r.T_M[0::2]                 # (k+½) Ts and k Ts
    assert np.all((at[:-1] == mid) | (at[:-1] == np.concatenate([[at[0]], mid[:-1]])))
    changes = np.count_nonzero(np.diff(r.T_M))
    assert changes <= s.t_end / s.sample_time + 1


@pytest.mark.parametrize("kw", [dict(), dict(observer="slow")])
def test_sampled_first_sample_updates_states(kw):
    s = Scenario(sample_time=0.05, **kw)
    r = simulate(s)
    assert _max_diff(_sampled_reference(s, r.t), r) <= 1e-6
