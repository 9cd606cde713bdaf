"""twomass.compute_metrics on hand-made signals with known answers; simulate/simulate_batch."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from twomass import Scenario, compute_metrics, simulate, simulate_batch
from twomass.simulate import METRIC_NAMES

T_END, T_D = 50.0, 25.0
N = 5001
T = np.linspace(0.0, T_END, N)
DT = T[1] - T[0]                                     # 0.01 s; T[2500] == 25.0 exactly
LN50 = math.log(50.0)
D = 0.3                                              # dip shape D s e^{-s}, s = t - t_d


def _metrics(w_L, w_M=None, T_M=None, *, ref=1.0, dist=0.5, t_d=T_D, lim=math.inf,
             div=math.inf, t=T):
    w_M = w_L if w_M is None else w_M
    T_M = np.zeros_like(t) if T_M is None else T_M
    return compute_metrics(t, w_L, w_M, T_M, ref_step=ref, disturbance_step=dist,
                           disturbance_time=t_d, torque_limit=lim, diverged_at=div)


def _dip_shape(t, t_d=T_D):
    s = np.clip(t - t_d, 0.0, None)
    return D * s * np.exp(-s)


def _first_order_with_dip(t=T):
    return 1.0 - np.exp(-t) - _dip_shape(t)


def _assert_no_nan(m, may_be_inf=("settling_time", "recovery_time")):
    assert set(m) == set(METRIC_NAMES)
    for k, v in m.items():
        if k == "stable":
            assert isinstance(v, bool)
        else:
            assert isinstance(v, float) and not math.isnan(v), (k, v)
            if k not in may_be_inf:
                assert math.isfinite(v), (k, v)


# --------------------------------------------------------- first order + load dip
def test_first_order_response_with_dip():
    m = _metrics(_first_order_with_dip())
    _assert_no_nan(m)
    assert m["overshoot"] == 0.0
    # |1 - w_L| = e^{-t} leaves the 2 % band for good at ln 50; the metric is the first
    # grid point inside
    assert LN50 <= m["settling_time"] <= LN50 + DT + 1e-12
    # largest drop D s e^{-s} at s = 1 (a grid point): D/e (base w_L(t_d) = 1 - e^{-25})
    assert m["dip"] == pytest.approx(D / math.e, abs=1e-10)
    # recovery: D s e^{-s} = 0.02 for s > 1 (the e^{-t} tail is < 1e-11 there)
    s_rec = brentq(lambda s: D * s * math.exp(-s) + math.exp(-T_D - s) - 0.02, 1.0, 20.0)
    assert s_rec <= m["recovery_time"] <= s_rec + DT + 1e-9
    assert m["stable"] is True
    # ∫ |1 - w_L| = ∫ e^{-t} + D ∫ s e^{-s}  (trapezoid error ~ dt^2/12 ∫ |f''|)
    iae = (1.0 - math.exp(-T_END)) + D * (1.0 - (1.0 + T_END - T_D) * math.exp(-(T_END - T_D)))
    assert m["iae"] == pytest.approx(iae, abs=2e-5)
    assert m["peak_torque"] == 0.0 and m["saturation_fraction"] == 0.0


def test_iae_trapezoid_accuracy():
    """iae is the trapezoid rule: exact for a piecewise-linear error, O(dt^2) otherwise."""
    t = np.linspace(0.0, 10.0, 11)
    w = 1.0 - np.where(t < 5, t, 10 - t) / 5.0       # |error| a triangle of height 1, width 10
    m = compute_metrics(t, w, w, np.zeros_like(t), ref_step=1.0, disturbance_step=0.0,
                        disturbance_time=10.0)
    assert m["iae"] == pytest.approx(5.0, abs=1e-13)
    errs = []
    for n in (101, 1001):
        t = np.linspace(0.0, math.pi, n)
        w = 1.0 - np.sin(t)                             # ∫_0^π sin = 2
        errs.append(abs(compute_metrics(t, w, w, np.zeros_like(t), ref_step=1.0,
                                        disturbance_step=0.0, disturbance_time=math.pi)["iae"]
                        - 2.0))
    trap = lambda h: 2.0 * h * h / 12.0                 # noqa: E731  (π h² /12 · mean |sin|)
    assert errs[0] == pytest.approx(trap(math.pi / 100), rel=0.01)
    assert errs[1] == pytest.approx(trap(math.pi / 1000), rel=0.01)


# --------------------------------------------------------- underdamped: 30 % overshoot
ZETA = -math.log(0.3) / math.sqrt(math.pi ** 2 + math.log(0.3) ** 2)
WN = 2.0
WD = WN * math.sqrt(1 - ZETA ** 2)


def _second_order(t):
    return 1.0 - np.exp(-ZETA * WN * t) * (np.cos(WD * t)
                                           + ZETA / math.sqrt(1 - ZETA ** 2) * np.sin(WD * t))


def _last_band_exit(f, band, t_max):
    """Last time |f(t) - 1| = band on [0, t_max] (dense scan + brentq)."""
    tt = np.linspace(0.0, t_max, 200001)
    g = np.abs(f(tt) - 1.0) - band
    idx = np.flatnonzero((g[:-1] > 0) & (g[1:] <= 0))
    k = idx[-1]
    return brentq(lambda x: abs(float(f(np.array(x))) - 1.0) - band, tt[k], tt[k + 1])


def test_thirty_percent_overshoot():
    w = _second_order(T)
    m = _metrics(w, dist=0.0)
    _assert_no_nan(m)
    assert m["overshoot"] == pytest.approx(0.3, abs=1e-4)    # peak at π/ω_d, sampled
    t_s = _last_band_exit(_second_order, 0.02, T_D)
    assert t_s <= m["settling_time"] <= t_s + DT + 1e-9
    assert m["dip"] == 0.0 and m["recovery_time"] == 0.0     # no load step
    assert m["stable"] is True


def test_negative_reference_step():
    w = -2.0 * _second_order(T)
    m = _metrics(w, ref=-2.0, dist=0.0)
    assert m["overshoot"] == pytest.approx(0.3, abs=1e-4)    # relative to |ref_step|
    t_s = _last_band_exit(_second_order, 0.02, T_D)          # band 2 % of |ref| scales too
    assert t_s <= m["settling_time"] <= t_s + DT + 1e-9
    assert m["stable"] is True


def test_overshoot_only_before_load_step():
    w = _first_order_with_dip() + 0.5 * (T > 30) * np.exp(-(T - 30))  # bump after t_d
    m = _metrics(w)
    assert m["overshoot"] == 0.0


# --------------------------------------------------------- load-step variants
def test_negative_disturbance_dip_is_a_rise():
    w = 1.0 - np.exp(-T) + _dip_shape(T)
    m = _metrics(w, dist=-0.5)
    assert m["dip"] == pytest.approx(D / math.e, abs=1e-10)
    s_rec = brentq(lambda s: D * s * math.exp(-s) - math.exp(-T_D - s) - 0.02, 1.0, 20.0)
    assert s_rec <= m["recovery_time"] <= s_rec + DT + 1e-9


def test_zero_reference_step():
    """ref_step = 0: overshoot/settling are 0; the recovery band is 2 % of the dip."""
    w = -_dip_shape(T)
    m = _metrics(w, ref=0.0, dist=1.0)
    _assert_no_nan(m)
    assert m["overshoot"] == 0.0 and m["settling_time"] == 0.0
    assert m["dip"] == pytest.approx(D / math.e, abs=1e-12)
    band = 0.02 * D / math.e
    s_rec = brentq(lambda s: D * s * math.exp(-s) - band, 1.0, 20.0)
    assert s_rec <= m["recovery_time"] <= s_rec + DT + 1e-9
    assert m["stable"] is True


def test_zero_disturbance_step():
    w = 1.0 - np.exp(-T)
    m = _metrics(w, dist=0.0)
    _assert_no_nan(m)
    assert m["dip"] == 0.0 and m["recovery_time"] == 0.0
    assert LN50 <= m["settling_time"] <= LN50 + DT + 1e-12


def test_zero_reference_and_disturbance_steps():
    z = np.zeros_like(T)
    m = _metrics(z, ref=0.0, dist=0.0)
    _assert_no_nan(m)
    for k in ("overshoot", "settling_time", "dip", "recovery_time", "peak_torque",
              "saturation_fraction", "iae"):
        assert m[k] == 0.0, k
    assert m["stable"] is True


def test_load_step_at_end_and_at_start():
    w = 1.0 - np.exp(-T)
    m = _metrics(w, t_d=T_END)                     # load step at the very end: no dip yet
    _assert_no_nan(m)
    assert m["dip"] == 0.0
    m = _metrics(_dip_shape(T, 0.0) * -1.0 + 1.0, t_d=0.0)   # load step at t = 0
    _assert_no_nan(m)
    assert m["dip"] == pytest.approx(D / math.e, abs=1e-12)


def test_never_settles_and_never_recovers_are_inf():
    w = 0.5 * (1.0 - np.exp(-T))                   # stays 50 % below the reference
    m = _metrics(w - _dip_shape(T))
    assert m["settling_time"] == math.inf
    assert m["recovery_time"] == math.inf
    assert m["stable"] is False                    # mean error in the tail > 10 % of max
    _assert_no_nan(m)


# --------------------------------------------------------- torque metrics
def test_peak_torque_and_saturation_fraction():
    lim = 1.2
    T_M = np.where(T <= 10.0, lim, 0.5 * np.sin(T))
    T_M[T > 40.0] = -lim                            # at the negative limit as well
    T_M[3000] = -1.7                                # a single larger spike (|T| > lim)
    m = _metrics(_first_order_with_dip(), T_M=T_M, lim=lim)
    assert m["peak_torque"] == 1.7
    # at the limit on [0, 10] and (40, 50] (+ the spike sample): 20 s of 50
    assert m["saturation_fraction"] == pytest.approx(20.0 / 50.0, abs=2 * DT / T_END)
    # no limiter: fraction 0, peak unchanged
    m = _metrics(_first_order_with_dip(), T_M=T_M)
    assert m["saturation_fraction"] == 0.0 and m["peak_torque"] == 1.7


def test_saturation_fraction_known_fraction_exact():
    t = np.linspace(0.0, 10.0, 1001)
    lim = 2.0
    T_M = np.where((t >= 2.0) & (t <= 4.5), -lim, 0.3)     # 2.5 s of 10 at the limit
    m = compute_metrics(t, 1 - np.exp(-t), 1 - np.exp(-t), T_M, ref_step=1.0,
                        disturbance_step=0.0, disturbance_time=10.0, torque_limit=lim)
    # trapezoid of the indicator: 2.5 s plus half an interval at each edge
    assert m["saturation_fraction"] == pytest.approx((2.5 + 0.01) / 10.0, abs=1e-12)
    assert m["peak_torque"] == lim


# --------------------------------------------------------- stability flag
def test_sustained_sinusoid_unstable():
    w = 1.0 - np.exp(-T) + 0.05 * np.sin(2.0 * T) * (T > 5)
    assert _metrics(w)["stable"] is False
    # sustained in the motor speed only
    w_L = _first_order_with_dip()
    w_M = w_L + 0.05 * np.sin(7.0 * T)
    assert _metrics(w_L, w_M)["stable"] is False


def test_growing_oscillation_unstable():
    w = 1.0 - np.exp(-T) + 1e-3 * np.exp(0.1 * T) * np.sin(3.0 * T)
    assert _metrics(w)["stable"] is False


def test_decaying_oscillation_stable():
    w = 1.0 - np.exp(-0.8 * T) * np.cos(3.0 * T) \
        - (T > T_D) * 0.2 * np.exp(-0.8 * (T - T_D)) * np.sin(3.0 * (T - T_D))
    m = _metrics(w)
    assert m["stable"] is True
    _assert_no_nan(m)


def test_tiny_residual_oscillation_stable():
    """An oscillation below 1e-3 of the largest error is not an instability."""
    w = 1.0 - np.exp(-T) + 5e-4 * np.sin(3.0 * T)
    assert _metrics(w)["stable"] is True


def test_finite_diverged_at_is_unstable():
    m = _metrics(_first_order_with_dip(), div=40.0)
    assert m["stable"] is False
    m = _metrics(_first_order_with_dip(), div=math.inf)
    assert m["stable"] is True


# --------------------------------------------------------- input checks
@pytest.mark.parametrize("lengths", [(10, 10, 10, 9), (10, 9, 10, 10), (10, 10, 11, 10),
                                     (1, 1, 1, 1), (0, 0, 0, 0)])
def test_mismatched_lengths_raise(lengths):
    a, b, c, d = (np.linspace(0, 1, n) for n in lengths)
    with pytest.raises(ValueError):
        compute_metrics(a, b, c, d, ref_step=1.0, disturbance_step=0.0, disturbance_time=0.5)


def test_accepts_lists():
    t = [0.0, 1.0, 2.0, 3.0]
    w = [0.0, 1.0, 1.0, 1.0]
    m = compute_metrics(t, w, w, [0.0, 0.5, 0.1, 0.0], ref_step=1.0, disturbance_step=0.0,
                        disturbance_time=3.0)
    assert m["peak_torque"] == 0.5
    assert m["iae"] == pytest.approx(0.5)


# --------------------------------------------------------- simulate / simulate_batch
def test_simulate_metric_keys():
    r = simulate(Scenario())
    assert tuple(r.metrics) == METRIC_NAMES
    _assert_no_nan(r.metrics)
    assert r.metrics["stable"] is True


def test_simulate_metrics_equal_compute_metrics_on_output_grid_when_no_refinement():
    """With one internal step per output interval the metrics are those of the output."""
    s = Scenario()
    r = simulate(s)
    assert s.t_end / 2000 * s.real_plant().omega_r <= 0.25     # no refinement of the grid
    m = compute_metrics(r.t, r.omega_L, r.omega_M, r.T_M, ref_step=s.ref_step,
                        disturbance_step=s.disturbance_step,
                        disturbance_time=s.disturbance_time, torque_limit=s.torque_limit,
                        diverged_at=r.diverged_at)
    assert m == r.metrics


BATCH = [
    Scenario(),
    Scenario(observer="slow"),
    Scenario(observer="pi", inertia_ratio=5.0, anti_windup=True),
    Scenario(observer="fast", inertia_ratio=0.05, fast_cutoff_ratio=200.0, err_JM=0.5),
    Scenario(observer="slow", inertia_ratio=20.0, backlash=0.0, torque_limit=math.inf),
    Scenario(sample_time=0.01),
    Scenario(K_s=400.0, J_total=2.0, inertia_ratio=3.0),          # refined internal grid
    Scenario(ref_step=0.0, disturbance_step=-2.0, disturbance_time=10.0, t_end=20.0),
    Scenario(inertia_ratio=1.0, err_JM=-0.5, err_JL=-0.5, backlash=0.0,
             torque_limit=math.inf),                               # diverges
    Scenario(inertia_ratio=0.05, err_JM=-0.5, err_JL=0.5, err_Ks=-0.5),   # limit cycle
]


def test_simulate_batch_equals_simulate():
    batch = simulate_batch(BATCH)
    assert tuple(batch) == METRIC_NAMES
    for name in METRIC_NAMES:
        assert batch[name].shape == (len(BATCH),)
    assert batch["stable"].dtype == bool
    for i, s in enumerate(BATCH):
        m = simulate(s).metrics
        for name in METRIC_NAMES:
            if name == "stable":
                assert bool(batch[name][i]) is m[name], (i, name)
            else:
                np.testing.assert_allclose(batch[name][i], m[name], rtol=1e-12, atol=1e-12,
                                           equal_nan=True, err_msg=f"{i} {name}")


def test_simulate_batch_empty_and_generator():
    empty = simulate_batch([])
    assert tuple(empty) == METRIC_NAMES
    assert all(v.shape == (0,) for v in empty.values())
    gen = simulate_batch(s for s in BATCH[:2])
    assert gen["stable"].tolist() == [True, True]


def test_simulate_batch_rejects_non_scenarios():
    with pytest.raises(ValueError, match="scenarios\\[1\\]"):
        simulate_batch([Scenario(), {"observer": "fast"}])


@pytest.mark.parametrize("n", [10, 100_002, 2.5, True, "100"])
def test_simulate_rejects_bad_n_points(n):
    with pytest.raises(ValueError, match="n_points"):
        simulate(Scenario(), n_points=n)


def test_simulate_rejects_non_scenario():
    with pytest.raises(ValueError, match="Scenario"):
        simulate({"observer": "fast"})


@pytest.mark.parametrize("n", [11, 101, 4001])
def test_simulate_n_points(n):
    r = simulate(Scenario(), n_points=n)
    assert r.t.size == n and r.omega_L.size == n and r.T_M.size == n
    assert r.t[-1] == 50.0


def test_diverged_run_metrics_have_no_nan():
    s = Scenario(inertia_ratio=1.0, err_JM=-0.5, err_JL=-0.5, err_Ks=0.0, backlash=0.0,
                 torque_limit=math.inf)
    r = simulate(s)
    assert r.diverged_at < s.t_end
    assert r.metrics["stable"] is False
    _assert_no_nan(r.metrics, may_be_inf=("settling_time", "recovery_time", "iae"))
    assert r.metrics["settling_time"] == math.inf        # it never settles for good
    assert r.metrics["iae"] == math.inf                  # documented: the error grows without bound
