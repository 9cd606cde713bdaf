"""The Identify tab's server side: what "Use this plant" sets, what a client may send.

No browser: the dashboard is built without a session (everything then runs at once) and driven
as the websocket would drive it. ``test_app_identify.py`` reads the same things off the page.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import twomass as tm
from twomass.identification import model_response
from twomass_app import exports
from twomass_app.dashboard import MAIN_TABS, Dashboard
from twomass_app.identify_view import NO_EXAMPLE, plant_changes

pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")


@pytest.fixture
def dash():
    d = Dashboard()
    d.main_tabs.active = MAIN_TABS.index("Identify")
    return d


def _view(d):
    return d.views["Identify"]


def test_use_this_plant_keeps_the_experiment_in_the_plants_time_unit():
    """From the paper's plant (J = K_s = 1: time unit 1 s) to J = 4, K_s = 100 (time unit
    √(4/100) = 0.2 s): times and the backlash (an angle at the same speeds) × 0.2, torques
    × √(4·100)/1 = 20, frictions × 20·0.2 = 4."""
    w = 5.0 * np.logspace(-1, 1, 100)
    g = model_response(w, 1.0, 3.0, 100.0, 0.5)
    fit = tm.identify({"frequency_rad_s": w, "magnitude_abs": abs(g),
                       "phase_rad": np.unwrap(np.angle(g))}, delay=False)
    fields = {**tm.Scenario().to_dict(), "friction_M": 0.01, "sample_time": 0.05}
    changes, said = plant_changes(fit, fields)
    assert changes["J_total"] == pytest.approx(4.0, rel=1e-4)
    assert changes["K_s"] == pytest.approx(100.0, rel=1e-4)
    assert changes["inertia_ratio"] == pytest.approx(3.0, rel=1e-4)
    assert changes["shaft_damping"] == pytest.approx(0.5, rel=1e-4)
    assert changes["err_JM"] == changes["err_JL"] == changes["err_Ks"] == 0.0
    assert changes["t_end"] == pytest.approx(50 * 0.2, rel=1e-3)
    assert changes["disturbance_time"] == pytest.approx(25 * 0.2, rel=1e-3)
    assert changes["sample_time"] == pytest.approx(0.05 * 0.2, rel=1e-3)
    assert changes["backlash"] == pytest.approx(0.01 * 0.2, rel=1e-3)
    assert changes["torque_limit"] == pytest.approx(1.2 * 20, rel=1e-3)
    assert changes["disturbance_step"] == pytest.approx(0.5 * 20, rel=1e-3)
    assert changes["friction_M"] == pytest.approx(0.01 * 4, rel=1e-3)
    assert "friction_L" not in changes                    # 0 stays 0
    assert "0.2" in said and "20" in said
    tm.Scenario.from_dict({**fields, **changes})          # a valid state


def test_use_this_plant_sets_the_state_and_the_margins_on_the_measurement(dash):
    v = _view(dash)
    v.example.value = "frf_mill.csv"
    fit = dash.store.measurement
    assert fit is not None and fit.measured.name == "frf_mill.csv"
    v.use.clicks += 1
    assert dash.store.notices == []
    st = dash.state
    assert st.J_total == pytest.approx(fit.plant.J_total, rel=5e-4)
    assert st.err_JM == st.err_JL == st.err_Ks == 0.0
    res = dash.store.results_of_state()
    assert res is not None
    for o in ("fast", "slow"):
        html = dash.compare.columns[o].gains.pane.object
        m = tm.measured_margins(st.scenario(o).loop(o), fit.measured)
        assert f"{m.phase_margin:.4g}°" in html


def test_a_click_without_measurement_changes_nothing_and_says_so(dash):
    v = _view(dash)
    before = dash.store.fields()
    v.use_plant()                                         # as a crafted click would
    assert dash.store.fields() == before
    assert any("no measurement is loaded" in n for n in dash.store.notices)


def test_a_bad_file_keeps_the_measurement_before_it(dash):
    v = _view(dash)
    v.example.value = "frf_paper.csv"
    fit = dash.store.measurement
    v.upload.filename = "x.csv"
    v.upload.value = b"frequency_hz,magnitude_db,phase_deg\n1,2\n"
    assert dash.store.measurement is fit
    assert any("x.csv" in n and "line 2" in n for n in dash.store.notices)
    # an empty file too (Panel reads it as no value)
    v.upload.filename, v.upload.value = "empty.csv", b""
    assert any("empty.csv" in n and "empty" in n for n in dash.store.notices)
    assert dash.store.measurement is fit


def test_the_example_select_refuses_what_is_not_an_example(dash):
    v = _view(dash)
    # a crafted websocket value: what Panel's Select maps from a label not among its options
    v.example._process_property_change({"value": "../../etc/passwd"})
    assert dash.store.measurement is None
    assert v.example.value == NO_EXAMPLE


def test_a_large_csv_refused_in_the_browser_names_the_csv_limit():
    n = exports.refused_upload({"name": ["big.csv"], "size": [3_500_000], "accept": [".csv"]})
    assert "big.csv" in n and "3.5 MB" in n and "2 MB" in n
    assert exports.refused_upload({"name": ["a"], "size": [1], "accept": [".exe"]}) is None
    # the parameter file's report, as before (no accept sent)
    assert "64 kB" in exports.refused_upload({"name": ["p.json"], "size": [100_000]})


def test_the_server_refuses_a_file_over_the_limit_the_browser_let_through(dash):
    v = _view(dash)
    v.load(b"# " + b"x" * (tm.measurement.MAX_BYTES + 10), "huge.csv")
    assert dash.store.measurement is None
    assert any("huge.csv" in n and "MB" in n for n in dash.store.notices)
    assert math.isfinite(dash.state.J_total)
