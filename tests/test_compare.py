"""twomass.compare: which observer is better, metric by metric, on hand-made metrics whose
verdicts are derived in the comments."""
import math

import pytest

import twomass as tm
from twomass.compare import COMPARED, TIE


def _metrics(**kw):
    m = dict(overshoot=0.2, settling_time=5.0, dip=0.5, recovery_time=5.0, peak_torque=1.0,
             saturation_fraction=0.0, stable=True)
    m.update(kw)
    return m


def _by_key(verdicts):
    return {v.metric: v for v in verdicts}


def test_lower_is_better_with_the_difference_in_points_or_percent():
    v = _by_key(tm.compare_observers(
        _metrics(overshoot=0.30, settling_time=10.0, dip=0.25, peak_torque=2.0),
        _metrics(overshoot=0.10, settling_time=4.0, dip=0.50, peak_torque=1.0), -1.0, -1.0))
    # overshoot 30 % vs 10 %: slow lower by 20 percentage points
    assert (v["overshoot"].better, v["overshoot"].how_much) == ("slow", "20.0 points lower")
    # settling 10 s vs 4 s: slow, 1 - 4/10 = 60 % shorter
    assert (v["settling_time"].better, v["settling_time"].how_much) == ("slow", "60% shorter")
    # dip 0.25 vs 0.5 rad/s: fast, 1 - 0.25/0.5 = 50 % smaller
    assert (v["dip"].better, v["dip"].how_much) == ("fast", "50% smaller")
    assert (v["peak_torque"].better, v["peak_torque"].how_much) == ("slow", "50% smaller")
    # equal recovery (5 s, 5 s) and saturation (0, 0): neither
    assert v["recovery_time"].better == v["saturation_fraction"].better == "neither"
    assert (v["dip"].fast, v["dip"].slow) == (0.25, 0.5)
    assert [x.metric for x in tm.compare_observers(_metrics(), _metrics(), -1, -1)] == list(COMPARED)


def test_differences_under_the_tie_threshold_name_neither():
    # 1.00 vs 1.0199 s: 1.99 % < TIE = 2 %; 1.00 vs 1.03 s: 2.9 % -> fast
    assert TIE == 0.02
    near = _by_key(tm.compare_observers(_metrics(settling_time=1.0),
                                        _metrics(settling_time=1.0199), -1, -1))
    assert near["settling_time"].better == "neither"
    far = _by_key(tm.compare_observers(_metrics(settling_time=1.0),
                                       _metrics(settling_time=1.03), -1, -1))
    assert (far["settling_time"].better, far["settling_time"].how_much) == ("fast", "3% shorter")
    # fractions compare in points: 20.0 % vs 21.9 % is 1.9 points -> neither; 24 % -> 4.0 points
    assert _by_key(tm.compare_observers(_metrics(overshoot=0.2), _metrics(overshoot=0.219),
                                        -1, -1))["overshoot"].better == "neither"
    assert _by_key(tm.compare_observers(_metrics(overshoot=0.2), _metrics(overshoot=0.24),
                                        -1, -1))["overshoot"].how_much == "4.0 points lower"


def test_a_time_never_reached_loses_and_two_never_reached_tie():
    v = _by_key(tm.compare_observers(_metrics(settling_time=math.inf, recovery_time=math.inf),
                                     _metrics(recovery_time=math.inf), -1, -1))
    assert (v["settling_time"].better, v["settling_time"].how_much) == ("slow",
                                                                         "only it reaches it")
    assert (v["recovery_time"].better, v["recovery_time"].how_much) == ("neither",
                                                                         "neither reaches it")


def test_decay_rate_is_minus_the_slowest_pole_and_an_unstable_loop_loses():
    # max Re -0.6 vs -0.2: decay 0.6 vs 0.2 1/s, fast 0.6 / 0.2 = 3x faster
    v = _by_key(tm.compare_observers(_metrics(), _metrics(), -0.6, -0.2))["decay_rate"]
    assert (v.fast, v.slow, v.better, v.how_much) == (0.6, 0.2, "fast", "3× faster decay")
    v = _by_key(tm.compare_observers(_metrics(), _metrics(), 0.1, -0.2))["decay_rate"]
    assert (v.better, v.how_much) == ("slow", "only its loop is stable")
    v = _by_key(tm.compare_observers(_metrics(), _metrics(), 0.1, 0.0))["decay_rate"]
    assert (v.better, v.how_much) == ("neither", "neither loop is stable")


def test_a_simulation_that_is_not_stable_loses_every_simulated_metric():
    # the fast run has the better numbers but is a limit cycle: they do not count
    v = tm.compare_observers(_metrics(overshoot=0.0, settling_time=1.0, stable=False),
                             _metrics(), -1.0, -0.5)
    simulated = [x for x in v if x.metric != "decay_rate"]
    assert {(x.better, x.how_much) for x in simulated} == {("slow", "only it is stable")}
    assert _by_key(v)["decay_rate"].better == "fast"          # the linear loops still compare
    both = tm.compare_observers(_metrics(stable=False), _metrics(stable=False), -1, -1)
    assert {x.better for x in both if x.metric != "decay_rate"} == {"neither"}


@pytest.mark.parametrize("bad", [math.nan, None, "0.2"])
def test_a_missing_or_nan_metric_is_named(bad):
    with pytest.raises(ValueError, match="slow observer's metric 'dip'"):
        tm.compare_observers(_metrics(), _metrics(dip=bad), -1, -1)
    with pytest.raises(ValueError, match="fast observer's max Re"):
        tm.compare_observers(_metrics(), _metrics(), math.nan, -1)


def test_the_default_scenarios_compare_as_their_own_simulations_say():
    # independent: the metrics of tm.simulate and the poles of Scenario.loop, compared by hand
    s = tm.Scenario()
    sims = {o: tm.simulate(s.replace(observer=o)).metrics for o in ("fast", "slow")}
    re = {o: float(max(s.loop(o).poles.real)) for o in ("fast", "slow")}
    v = _by_key(tm.compare_observers(sims["fast"], sims["slow"], re["fast"], re["slow"]))
    for key in ("overshoot", "settling_time", "dip", "recovery_time"):
        a, b = sims["fast"][key], sims["slow"][key]
        assert (v[key].fast, v[key].slow) == (a, b)
        rel = abs(a - b) if key == "overshoot" else abs(a - b) / max(a, b)
        assert v[key].better == ("neither" if rel < TIE else "fast" if a < b else "slow")
    assert v["decay_rate"].better == ("fast" if re["fast"] < re["slow"] else "slow")
