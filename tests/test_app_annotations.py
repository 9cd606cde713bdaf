"""The speed plots' annotations (issue 14, item 2): where each metric of a simulation is.

``compute.annotate`` places the marks; every check here relates them to the metrics the
kernel computed independently (``twomass.compute_metrics``' definitions): the overshoot's peak
is at ref·(1 + overshoot), the dip's lowest point at (speed at the step) − dip, the settling
and recovery lines at their times. The page's text and the canvas marks follow the state's
``annotations`` switch without a recomputation.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import twomass as tm
from twomass_app.compute import annotate


def _base(sim):
    """ω_L at the load step (the kernel's base of the dip: the sample at t_d)."""
    t, w = np.asarray(sim.t), np.asarray(sim.omega_L)
    return float(w[np.searchsorted(t, sim.scenario.disturbance_time)])


@pytest.mark.parametrize("observer", ["fast", "slow", "pi"])
@pytest.mark.parametrize("changes", [{}, {"inertia_ratio": 0.2}, {"inertia_ratio": 5.0},
                                     {"ref_step": 2.0, "disturbance_step": 0.8}])
def test_marks_sit_where_the_metrics_say(observer, changes):
    sim = tm.simulate(tm.Scenario(observer=observer, **changes))
    m, ref = sim.metrics, sim.scenario.ref_step
    a = annotate(sim)
    assert {k: a[k] for k in ("overshoot", "settling_time", "dip", "recovery_time")} == {
        k: m[k] for k in ("overshoot", "settling_time", "dip", "recovery_time")}
    t_peak, w_peak = a["peak"]
    assert w_peak == pytest.approx(ref * (1 + m["overshoot"]), rel=1e-12)
    assert t_peak < sim.scenario.disturbance_time
    t_dip, w_dip = a["dip_at"]
    assert _base(sim) - w_dip == pytest.approx(m["dip"], rel=1e-12)
    assert t_dip >= sim.scenario.disturbance_time
    assert a["band"] == pytest.approx((0.98 * ref, 1.02 * ref))    # ±2 % of |ref_step|
    assert a["settled_at"] == m["settling_time"]
    assert a["recovered_at"] == pytest.approx(sim.scenario.disturbance_time
                                              + m["recovery_time"])


def test_what_does_not_happen_is_not_marked():
    # no load step: no dip, no recovery; no reference step: no peak, no band
    a = annotate(tm.simulate(tm.Scenario(disturbance_step=0.0)))
    assert a["dip_at"] is None and a["recovered_at"] is None and a["peak"] is not None
    a = annotate(tm.simulate(tm.Scenario(ref_step=0.0)))
    assert a["peak"] is None and a["settled_at"] is None and a["band"] == (0.0, 0.0)
    # a load step at 3 s, before the speed settles (at 6.43 s with the defaults): it never
    # settles before the step (the metric is inf), so no settling line
    sim = tm.simulate(tm.Scenario(disturbance_time=3.0, t_end=8.0))
    a = annotate(sim)
    assert math.isinf(sim.metrics["settling_time"]) and a["settled_at"] is None


def test_the_switch_hides_and_shows_every_mark_without_recomputing():
    from twomass_app.dashboard import Dashboard

    d = Dashboard(query="annotations=off")
    col = d.compare.columns["fast"]
    marks = col.figs.annotation_marks
    assert not col.caption.visible and col.figs.annotated.data["x"] == []
    assert not any(marks[k].visible for k in ("band", "settled", "recovered"))
    results = d.store.results
    d.state.annotations = "on"
    assert d.store.results is results                     # nothing recomputed
    sim = tm.simulate(tm.Scenario(observer="fast"))
    assert col.caption.visible and "overshoot 47.7%" in col.caption.object
    assert marks["settled"].visible and marks["settled"].location == sim.metrics["settling_time"]
    assert col.figs.annotated.data["marker"] == ["inverted_triangle", "triangle"]
    assert d.state.values()["annotations"] == "on"
