"""The simulation's ``stable`` flag against the poles of the real linear closed loop.

The flag (twomass.compute_metrics) is a time-domain heuristic on the last 2 × 10 % of the
run (W = 5 s windows of the 50 s default): divergence, a peak-to-peak range in the last
window that is not below 90 % of the window before, or a large mean error.  It therefore
agrees with ``Scenario.loop().stable`` only away from the stability boundary:

* band: a linearly stable mode with decay rate σ keeps e^{-σW} >= 0.9 of its range over one
  window when σ <= ln(1/0.9)/W = 0.021 1/s, and a mildly unstable mode needs a few time
  constants to dominate — the comparison is made only where the largest real part of the
  poles satisfies |max Re p| > 0.05 1/s (BAND);
* slow oscillations: a range over a window shorter than half a period depends on the phase
  of the oscillation, so a decaying oscillation with |Im p| < π/W can look sustained.  Such
  loops (a pole with Re p > -0.2 and 0 < |Im p| < π/W) are excluded from the equality and
  collected in a separate (xfail) test.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from twomass import Scenario, simulate, simulate_batch

BAND = 0.05                 # |max Re p| must exceed this (1/s) for the flags to be compared
W = 5.0                     # the flag's window: 10 % of t_end = 50 s
RATIOS = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
ERRS = (-0.5, 0.0, 0.5)


def _grid(**extra):
    return [Scenario(inertia_ratio=R, observer=obs, err_JM=e[0], err_JL=e[1], err_Ks=e[2],
                     **extra)
            for R in RATIOS for obs in ("fast", "slow", "pi")
            for e in itertools.product(ERRS, repeat=3)]


LINEAR = _grid(backlash=0.0, torque_limit=math.inf)


def _poles(s):
    return s.loop().poles


def _slow_oscillation(p):
    osc = p[(np.abs(p.imag) > 1e-9) & (np.abs(p.imag) < math.pi / W)]
    return bool(osc.size) and osc.real.max() > -0.2


@pytest.fixture(scope="module")
def linear_batch():
    return simulate_batch(LINEAR)


def test_grid_covers_both_sides(linear_batch):
    lin = np.array([s.loop().stable for s in LINEAR])
    assert lin.sum() > 500 and (~lin).sum() > 30      # 684 stable, 45 unstable
    assert len(LINEAR) == 9 * 3 * 27


def test_flag_equals_linear_stability_outside_band(linear_batch):
    compared = mismatched = 0
    for s, flag in zip(LINEAR, linear_batch["stable"]):
        p = _poles(s)
        max_re = p.real.max()
        if abs(max_re) <= BAND:
            continue
        if max_re < 0 and _slow_oscillation(p):
            continue
        compared += 1
        if bool(flag) != (max_re < 0):
            mismatched += 1
            print("mismatch", s, max_re, flag)
    assert compared > 600
    assert mismatched == 0


def test_band_cases_are_rare_and_one_sided(linear_batch):
    """Inside the band the only disagreements are slowly decaying (stable) loops flagged
    unstable; a linearly unstable loop is never flagged stable, and few loops are affected."""
    in_band = mismatched = 0
    for s, flag in zip(LINEAR, linear_batch["stable"]):
        max_re = _poles(s).real.max()
        if abs(max_re) <= BAND:
            in_band += 1
            if bool(flag) != (max_re < 0):
                mismatched += 1
                assert max_re < 0 and not flag, (s, max_re)
    assert in_band < 0.1 * len(LINEAR)              # 38 of 729
    assert mismatched <= in_band


def test_linearly_unstable_loops_diverge_without_limit(linear_batch):
    for s, flag in zip(LINEAR, linear_batch["stable"]):
        if not s.loop().stable:
            assert not flag


def test_unstable_examples_single_runs():
    """A couple of unstable loops through simulate(): NaN after a finite divergence time."""
    for s in (Scenario(inertia_ratio=1.0, err_JM=-0.5, err_JL=0.5, backlash=0.0,
                       torque_limit=math.inf),
              Scenario(inertia_ratio=0.05, err_JM=-0.5, backlash=0.0, torque_limit=math.inf)):
        assert not s.loop().stable
        r = simulate(s)
        assert r.diverged_at < s.t_end
        assert r.metrics["stable"] is False


def test_limited_unstable_loops_still_flagged():
    """With the paper's torque limit and backlash, linearly unstable loops settle into
    saturation-bounded limit cycles (or run away): never flagged stable."""
    unstable = [s for s in _grid() if not s.loop().stable]
    assert len(unstable) >= 30
    cases = unstable + [s.replace(anti_windup=True) for s in unstable]
    res = simulate_batch(cases)
    assert not np.any(res["stable"]), [c for c, f in zip(cases, res["stable"]) if f]
    # the limit is active in these runs
    assert np.all(res["saturation_fraction"] > 0.0)


def test_limited_unstable_loops_respect_the_limit():
    unstable = [s for s in _grid() if not s.loop().stable]
    res = simulate_batch(unstable + [s.replace(anti_windup=True) for s in unstable])
    finite = ~np.isnan(res["iae"])
    assert np.all(res["peak_torque"][finite] <= 1.2 * (1 + 1e-12))
    assert np.all(res["peak_torque"] <= 1.2 * (1 + 1e-12))


def test_limited_stable_loops_outside_band_flagged_stable():
    """The same grid with limit and backlash: clearly stable linear loops stay stable."""
    stable = []
    for s in _grid():
        p = _poles(s)
        if p.real.max() < -0.3 and not _slow_oscillation(p):
            stable.append(s)
    assert len(stable) > 200
    res = simulate_batch(stable)
    bad = [s for s, f in zip(stable, res["stable"]) if not f]
    # the only exception is a missed limiter switch of the kernel (the engine stays at
    # T_M = +1.2 after t = 1.2 s while the reference leaves saturation; its ω_L runs away to 47
    # rad/s): xfail test_missed_limiter_switch in test_simulate_accuracy.py
    assert not bad, bad[:3]


KNOWN_MISSED_SWITCH = Scenario(inertia_ratio=0.1, observer="fast", err_JM=0.0, err_JL=0.0,
                               err_Ks=0.5)


# A clearly stable loop (max Re p = -0.168, transient decays by e^{-0.168·25} ≈ 0.015 after
# the load step) whose 15 s oscillation period spans three 5 s windows: window ranges
# 0.32, 0.038, 0.048 — the last exceeds 90 % of the one before, so the run is flagged unstable.
def test_slow_decaying_oscillation_flagged_stable():
    s = Scenario(inertia_ratio=5.0, observer="slow", err_JM=0.5, err_JL=0.5, err_Ks=0.0,
                 backlash=0.0, torque_limit=math.inf)
    p = _poles(s)
    assert p.real.max() == pytest.approx(-0.168, abs=1e-3)
    assert simulate(s).metrics["stable"] is True
