"""The Tolerances tab's server side: the spreads it asks for, what it shows after a run, what a
client may send, where the work runs.

No browser: the dashboard is built without a session and driven as the websocket would drive
it; the job runs on the process's map queue (a worker thread), and the tests poll for its end.
``test_app_tolerances.py`` reads the rendered page.
"""
from __future__ import annotations

import math
import re

import pytest
from conftest import wait_until

import twomass as tm
from twomass import tolerance
from twomass.scenario import BOUNDS
from twomass_app import tolerance_view
from twomass_app.dashboard import MAIN_TABS, Dashboard
from twomass_app.tolerance_view import RATIOS, SPREADS, spread_of

pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")


@pytest.fixture
def dash(monkeypatch):
    monkeypatch.delenv(tolerance.SCHEDULER_ENV, raising=False)
    d = Dashboard()
    d.main_tabs.active = MAIN_TABS.index("Tolerances")
    return d


def _view(d):
    return d.views["Tolerances"]


def _run(v, timeout=120):
    v.button.clicks += 1
    assert wait_until(lambda: v._job is None and v.result is not None, timeout), v.status.object
    return v.result


def test_spreads_about_the_page_clipped_to_the_bounds():
    """± about the value, 0..width for the backlash, ± a fraction of the torque limit; clipped
    to the field's bounds; a zero width or an infinite limit leaves the field fixed."""
    fields = {"err_JL": 0.4, "err_JM": 0.0, "err_Ks": 0.0, "backlash": 0.0,
              "torque_limit": math.inf}
    got = spread_of({"err_JL": 0.2, "err_JM": 0.0, "err_Ks": 0.1, "backlash": 0.02,
                     "torque_limit": 0.2}, fields)
    # err_JL: 0.4 ± 0.2 = [0.2, 0.6], cut at the field's upper bound (0.5)
    assert BOUNDS["err_JL"][1] < 0.6
    assert got["err_JL"] == ("uniform", 0.4 - 0.2, BOUNDS["err_JL"][1])
    assert "err_JM" not in got and "torque_limit" not in got
    assert got["err_Ks"] == ("uniform", -0.1, 0.1)
    assert got["backlash"] == ("uniform", 0.0, 0.02)
    assert spread_of({"torque_limit": 0.5}, {"torque_limit": 4.0})["torque_limit"] == \
        ("uniform", 2.0, 6.0)


def test_the_table_shows_the_core_monte_carlo_at_each_ratio(dash):
    """The table's cells are twomass.monte_carlo's probabilities and Wilson intervals for the
    page's scenario at each R0 of RATIOS (seed = the ratio's index)."""
    v = _view(dash)
    v.n.value = 100
    res = _run(v)
    base = dash.store.state.scenario("fast")
    spread = spread_of({k: d for k, (_, _, d) in SPREADS.items()},
                       base.to_dict() | {"torque_limit": base.torque_limit})
    cells = re.findall(r'<th scope="row">([^<]+)</th><td class="num">([^<]+)</td>'
                       r'<td class="num">([^<]+)</td>', v.table.object)
    assert [float(r) for r, _, _ in cells] == list(RATIOS)
    for k, (r, *shown) in enumerate(cells):
        mc = tm.monte_carlo(base.replace(inertia_ratio=float(r)), spread, 100,
                            spec={"overshoot": 0.5, "settling_time": 20.0, "stable": True},
                            seed=k, observers=("fast", "slow"))
        assert res[float(r)].probability == mc.probability
        for o, text in zip(("fast", "slow"), shown):
            lo, hi = mc.interval[o]
            assert text == (f"{100 * mc.probability[o]:.1f} % [{100 * lo:.1f} … "
                            f"{100 * hi:.1f}]"), (r, o, text)
    assert "on this server&#x27;s threads" in v.status.object


def test_a_bad_number_entry_is_refused_with_its_label_and_kept(dash):
    v = _view(dash)
    w = v.inputs["err_JL"]
    for raw in (float("nan"), float("inf"), 1e308, -1.0, "abc"):
        dash.store.notices = []
        w._process_property_change({"value": raw})
        assert w.value == SPREADS["err_JL"][2]
        assert any(SPREADS["err_JL"][0] in n and "kept 0.2" in n for n in dash.store.notices), \
            (raw, dash.store.notices)


def test_a_choice_not_offered_is_refused_with_its_label(dash):
    v = _view(dash)
    for w, raw in ((v.n, "1000000"), (v.at, "0.3"), (v.metric, "rm -rf")):
        before = w.value
        w._process_property_change({"value": raw})
        assert w.value == before
        assert any(w.label in n for n in dash.store.notices), (w.label, dash.store.notices)


def test_loading_without_a_failing_sample_says_so(dash):
    v = _view(dash)
    state = dash.store.state.param.values()
    v.load_failing()
    assert any("Load into Compare" in n and "nothing changed" in n for n in dash.store.notices)
    assert dash.store.state.param.values() == state


def test_every_spread_zero_says_nothing_varies(dash):
    v = _view(dash)
    for w in v.inputs.values():
        w.value = 0.0
    v.button.clicks += 1
    assert "nothing varies" in v.status.object and v._job is None


def test_a_run_counts_as_running_until_its_result_is_drawn(dash, monkeypatch):
    """Whoever sees the job gone (``_job is None``: the button's guard, a waiting test) sees its
    status and plots drawn. Without a session the result arrives on the worker thread; with the
    job cleared before the drawing, a poll from another thread read "Computing …" after the run
    (CI, three workers on two cores)."""
    v = _view(dash)
    running_while_drawn = []
    draw = v._draw

    def spy():
        running_while_drawn.append(v._job is not None)
        draw()
    monkeypatch.setattr(v, "_draw", spy)
    v.n.value = 100
    _run(v)
    assert running_while_drawn == [True]
    assert "Computing" not in v.status.object and v.button.disabled is False


def test_an_unreachable_scheduler_runs_here_and_says_so(dash, monkeypatch):
    """TWOMASS_DASK_SCHEDULER naming a port nobody listens on: the tab says beforehand where it
    will run, then runs on this server's threads and says why."""
    monkeypatch.setenv(tolerance.SCHEDULER_ENV, "tcp://127.0.0.1:9")
    monkeypatch.setattr(tolerance, "CONNECT_TIMEOUT", "1s")
    monkeypatch.setattr(tolerance_view, "_UNREACHABLE", {})
    v = _view(dash)
    v._say_idle()
    assert "on the Dask cluster at tcp://127.0.0.1:9" in v.status.object
    v.n.value = 100
    _run(v)
    assert "on this server&#x27;s threads: the Dask scheduler at" in v.status.object \
        and "cannot be reached" in v.status.object, v.status.object


def test_a_run_done_before_its_submit_returns_leaves_the_button_free(dash, monkeypatch):
    """The tab notes its run as running before it queues it: noted after, a run that was already
    done stayed "running" for good (its button disabled, every later press refused)."""
    from conftest import AtOnce
    from twomass_app import jobs

    monkeypatch.setattr(tolerance_view, "MAPS", jobs.MapQueue(executor=AtOnce()))
    v = _view(dash)
    v.n.value = 100
    v.button.clicks += 1
    assert v.result is not None and v._job is None and v.button.disabled is False
    assert "Computing" not in v.status.object
