"""The simulation's ``stable`` flag against the poles of the real linear closed loop.

The flag (twomass.compute_metrics, ``metrics`` in twomass/_kernel.py) is a time-domain
heuristic on the last two windows of the run, W = min(20 % of the run, half the time after the
load step) = 10 s for the 50 s default: divergence, an RMS deviation over the last window that
is not below 90 % of the window before (or, at the torque limit, over the last two half
windows), or a large mean error.  It therefore agrees with ``Scenario.loop().stable`` only away
from the stability boundary:

* band: a linearly stable mode with decay rate σ keeps e^{-σW} >= 0.9 of its RMS over one
  window when σ <= ln(1/0.9)/W = 0.011 1/s, and a mildly unstable mode needs a few time
  constants to dominate — the comparison is made only where the largest real part of the
  poles satisfies |max Re p| > 0.05 1/s (BAND);
* slow oscillations: the RMS over a window shorter than one period depends on the phase of
  the oscillation, so a decaying oscillation with a period over W (0 < |Im p| < 2π/W) that
  decays by less than e^{-2} per window (Re p > -0.2 1/s) can look sustained.  Such loops are
  left out of the equality (several of the grid's are flagged unstable);
  ``test_slow_decaying_oscillation_flagged_stable`` pins one that is flagged right.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from twomass import Scenario, simulate, simulate_batch

BAND = 0.05                 # |max Re p| must exceed this (1/s) for the flags to be compared
W = min(0.2 * Scenario().t_end, 0.5 * (Scenario().t_end - Scenario().disturbance_time))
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
    osc = p[(np.abs(p.imag) > 1e-9) & (np.abs(p.imag) < 2 * math.pi / W)]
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


#: Mildly unstable loops (0 < max Re p <= BAND): the grid's band holds stable loops only.
NEAR_UNSTABLE = [Scenario(inertia_ratio=0.1, observer="fast", err_JM=-0.05, err_JL=e,
                          err_Ks=-0.35, backlash=0.0, torque_limit=math.inf)
                 for e in (-0.5, 0.0, 0.45)]


def test_band_cases_are_rare_and_one_sided(linear_batch):
    """Inside the band the flag may call a slowly decaying (stable) loop unstable, but never a
    linearly unstable loop stable; few loops of the grid lie in the band."""
    band = []
    for s, flag in zip(LINEAR, linear_batch["stable"]):
        max_re = _poles(s).real.max()
        if abs(max_re) <= BAND:
            band.append((s, bool(flag), max_re))
    assert 10 <= len(band) < 0.1 * len(LINEAR)      # 38 of 729
    near = simulate_batch(NEAR_UNSTABLE)["stable"]
    band += [(s, bool(flag), _poles(s).real.max()) for s, flag in zip(NEAR_UNSTABLE, near)]
    assert all(0 < _poles(s).real.max() <= BAND for s in NEAR_UNSTABLE)
    assert not [(s, max_re) for s, flag, max_re in band if max_re >= 0 and flag]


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
    assert not bad, bad[:3]


# A clearly stable loop (max Re p = -0.168, transient decays by e^{-0.168·25} ≈ 0.015 after
# the load step) whose 15 s oscillation period is longer than the window: one of the loops
# _slow_oscillation leaves out of the comparison, flagged stable (peak-to-peak ranges over 5 s
# windows, the flag before its RMS windows, called it unstable).
def test_slow_decaying_oscillation_flagged_stable():
    s = Scenario(inertia_ratio=5.0, observer="slow", err_JM=0.5, err_JL=0.5, err_Ks=0.0,
                 backlash=0.0, torque_limit=math.inf)
    p = _poles(s)
    assert p.real.max() == pytest.approx(-0.168, abs=1e-3)
    assert simulate(s).metrics["stable"] is True
