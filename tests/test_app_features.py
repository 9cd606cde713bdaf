"""Dashboard features beyond the paper: robustness map, variants, import, sampled Bode, theory."""
import math

import numpy as np
import pytest

import twomass as tm
from _shown import assert_shown, columns_of


@pytest.fixture()
def dash():
    from twomass_app.dashboard import Dashboard

    return Dashboard()


def test_robustness_cells_equal_simulate_and_a_click_loads_the_cell(dash):
    from twomass_app.robustness_view import BEYOND

    view = dash.robustness
    view.n.value = 10
    view.axis.value = "err_Ks"
    seen = []
    m = view.compute_now(progress=seen.append)
    assert seen[-1] == 1.0
    img = np.asarray(view.sources["slow"].data["image"][0])
    assert img.shape == (10, 10) and np.all(np.isfinite(img))
    for i, j in ((0, 0), (4, 7), (9, 3)):
        scen = dash.state.scenario("slow").replace(inertia_ratio=float(m.inertia_ratio[j]),
                                                  err_Ks=float(m.error[i]))
        want = tm.simulate(scen, n_points=m.n_points).metrics["overshoot"]
        assert img[i, j] == (want if math.isfinite(want) else BEYOND)

    class Tap:
        x, y = math.log10(m.inertia_ratio[7]), m.error[2]
    view._tap("fast", Tap())
    assert dash.state.inertia_ratio == pytest.approx(m.inertia_ratio[7], rel=1e-12)
    assert dash.state.err_Ks == pytest.approx(m.error[2], rel=1e-12)
    assert dash.main_tabs.active == 0
    assert_shown(dash.compare.figs["fast"].time.data,
                 columns_of(tm.simulate(dash.state.scenario("fast"))))


def test_variants_table_rows_are_the_simulations_of_each_variant(dash):
    from twomass_app.dashboard import MAIN_TABS

    from twomass_app.compute import VARIANT_METRICS

    dash.main_tabs.active = MAIN_TABS.index("Variants")
    rows = _table_rows(dash.views["Variants"].table.object)
    k = VARIANT_METRICS.index("overshoot")       # columns: variant, then per observer the metrics
    fast_os, slow_os = 1 + k, 1 + len(VARIANT_METRICS) + k
    yuki = tm.simulate(dash.state.scenario("fast").replace(fast_H=math.sqrt(5)))
    assert rows[_row(rows, "Yuki: H = √5")][fast_os] == f"{yuki.metrics['overshoot']:.1%}"
    ip = tm.simulate(dash.state.scenario("slow").replace(reference_path="ip"))
    assert rows[_row(rows, "I-P reference path")][slow_os] == f"{ip.metrics['overshoot']:.1%}"
    dash.state.err_JL = -0.2                              # recomputed while the tab is open
    rows = _table_rows(dash.views["Variants"].table.object)
    now = tm.simulate(dash.state.scenario("fast"))
    assert rows[_row(rows, "as set")][fast_os] == f"{now.metrics['overshoot']:.1%}"


def _table_rows(text):
    """Cell texts of the body rows of an HTML table."""
    import html
    import re

    body = text.split("<tbody>", 1)[1]
    return [[html.unescape(c) for c in re.findall(r"<t[hd][^>]*>(.*?)</t[hd]>", tr)]
            for tr in re.findall(r"<tr>(.*?)</tr>", body)]


def _row(rows, label):
    return [r[0] for r in rows].index(label)


def test_imported_parameter_file_applies_like_a_link(dash):
    from twomass_app import exports

    values = dash.state.values()
    values.update(inertia_ratio=5.0, fast_H=math.sqrt(5), reference_path="ip",
                  torque_limit=math.inf, view="slow")
    text = exports.params_json(values)
    notices = _export(dash).import_values(*exports.params_from_json(text), "lecture.json")
    assert notices == []
    assert dash.state.values() == values
    notices = _export(dash).import_values(*exports.params_from_json('{"inertia_ratio": "abc"}'), "x.json")
    assert any("inertia_ratio" in n for n in notices) and dash.notice.pane.visible
    assert dash.state.values() == values


@pytest.mark.parametrize("text, reason", [
    ("hello, not JSON", "not valid JSON"), ("[1, 2]", "JSON object"), ("", "empty"),
    (b"\xff\xfe", "UTF-8")])
def test_a_file_that_cannot_be_read_changes_nothing_and_says_why(dash, text, reason):
    from twomass_app import exports

    dash.state.param.update(inertia_ratio=3.0, err_JM=-0.2, backlash=0.0)
    before = dash.state.values()
    data = dict(dash.compare.figs["fast"].time.data)
    notices = _export(dash).import_values(*exports.params_from_json(text), "lecture.json")
    assert dash.state.values() == before
    assert dash.compare.figs["fast"].time.data["omega_L"] is data["omega_L"]     # nothing recomputed
    assert len(notices) == 1
    assert notices[0].startswith("In the file 'lecture.json': ") and reason in notices[0]
    assert "nothing changed" in notices[0] and "link" not in notices[0]
    assert "lecture.json" in dash.notice.pane.object and dash.notice.pane.visible


def test_a_file_sets_only_its_valid_fields_and_conflicts_keep_the_current_value(dash):
    from twomass_app import exports

    dash.state.param.update(inertia_ratio=3.0, t_end=100.0, disturbance_time=80.0)
    before = dash.state.values()
    # err_JL valid; t_end = 60 conflicts with the current load-step time 80: kept at 100
    notices = _export(dash).import_values(*exports.params_from_json('{"err_JL": -0.1, "t_end": 60}'),
                                 "partial.json")
    assert dash.state.values() == {**before, "err_JL": -0.1}
    assert len(notices) == 1 and "t_end=60 refused" in notices[0] and "kept 100" in notices[0]


def test_sampled_time_gives_the_discrete_bode_below_nyquist(dash):
    dash.state.sample_time = 0.05
    dash.compare.columns["fast"].tabs.active = 1
    w = np.asarray(dash.compare.figs["fast"].freq.data["w"], dtype=float)
    assert w.max() < math.pi / 0.05 and w.size > 100
    loop = tm.sampled_loop(dash.state.scenario("fast"))
    want = 20 * np.log10(np.abs(loop.frequency_response(w, ("plant_observed",))["plant_observed"]))
    np.testing.assert_allclose(dash.compare.figs["fast"].freq.data["obs_db"], want, rtol=1e-4, atol=1e-4)
    cont = dash.state.scenario("fast").replace(sample_time=0.0).loop()
    gap = np.abs(want - 20 * np.log10(np.abs(cont.frequency_response(w, ("plant_observed",))["plant_observed"])))
    assert gap.max() > 0.1                                  # the discrete loop really differs


def test_theory_tab_is_built_when_first_opened(dash):
    from twomass_app.dashboard import MAIN_TABS

    assert dash.boxes["Theory"].objects == []
    dash.main_tabs.active = MAIN_TABS.index("Theory")
    assert len(dash.boxes["Theory"].objects) == 1


def _document(dash):
    from bokeh.document import Document

    doc = Document()
    doc.add_root(dash.__panel__().get_root(doc))
    return doc


def test_first_document_holds_only_the_open_tabs_and_tabs_join_when_opened(dash):
    doc = _document(dash)
    names = {m.name for m in doc.models if getattr(m, "name", None)}
    assert {"time_fast", "time_slow"} <= names
    assert {"gains-fast", "gains-slow"} <= _tables(doc)
    # Compare -> Time responses is open: no Bode, pole, CDM, map or variants models yet
    assert not names & {"freq_fast", "freq_slow", "poles_real_fast", "cdm_a_real_slow",
                        "robustness_fast"}
    assert "variants" not in _tables(doc)
    assert len(doc.models) < 450, len(doc.models)          # was 1183 with every tab built
    assert all(not dash.compare.figs[o].built(g) for o in ("fast", "slow")
               for g in ("freq", "poles", "cdm"))

    dash.compare.columns["fast"].tabs.active = 1                             # both columns follow
    names = {m.name for m in doc.models if getattr(m, "name", None)}
    assert {"freq_fast", "freq_slow"} <= names
    fr = dash.state.scenario("slow").loop().frequency_response(
        np.asarray(dash.compare.figs["slow"].freq.data["w"], dtype=float), ("plant_bare",))
    np.testing.assert_allclose(dash.compare.figs["slow"].freq.data["bare_db"],
                               20 * np.log10(np.abs(fr["plant_bare"])), rtol=1e-5, atol=1e-5)
    dash.main_tabs.active = 2                                # Variants
    assert "variants" in _tables(doc)
    assert dash.views["Variants"].table.object.count("<tr>") > 4


def _tables(doc) -> set:
    """data-table names of the HTML tables in a document."""
    import html
    import re

    return {name for m in doc.models if type(m).__name__ == "HTML" and "text" in m.properties()
            for name in re.findall(r'data-table="([^"]+)"', html.unescape(m.text or ""))}


def _fit(dash, cols):
    pi = tm.simulate(dash.state.scenario("pi"))
    v = np.concatenate([getattr(tm.simulate(dash.state.scenario(o)), c) for o in ("fast", "slow")
                        for c in cols if not c.startswith("pi_")]
                       + [getattr(pi, c[3:]) for c in cols if c.startswith("pi_")])
    lo, hi = v.min(), v.max()
    p = 0.05 * (hi - lo)                                    # DataRange1d's padding
    return lo - p, hi + p


def test_time_ranges_fit_the_data_on_the_server_and_keep_a_users_zoom(dash):
    speed, torque, t = (dash.compare.figs["fast"].speed.y_range, dash.compare.figs["slow"].torque.y_range,
                        dash.compare.figs["slow"].speed.x_range)
    assert speed is dash.compare.figs["slow"].speed.y_range          # shared by both observers
    cols = ("omega_ref", "omega_M", "omega_L", "pi_omega_L")
    np.testing.assert_allclose((speed.start, speed.end), _fit(dash, cols), rtol=1e-12)
    np.testing.assert_allclose((t.start, t.end), (0.0, dash.state.t_end), rtol=1e-12)
    tcols = ("T_M", "T_s", "d_hat", "pi_T_M")
    np.testing.assert_allclose((torque.start, torque.end), _fit(dash, tcols), rtol=1e-12)

    speed.update(start=0.9, end=1.1)                         # the user zooms (synced back)
    dash.state.err_JL = -0.4
    assert (speed.start, speed.end) == (0.9, 1.1)            # the zoom stays
    np.testing.assert_allclose((speed.reset_start, speed.reset_end), _fit(dash, cols), rtol=1e-12)
    np.testing.assert_allclose((torque.start, torque.end), _fit(dash, tcols), rtol=1e-12)

    speed.update(start=speed.reset_start, end=speed.reset_end)   # reset tool: fitting again
    dash.state.inertia_ratio = 0.5
    np.testing.assert_allclose((speed.start, speed.end), _fit(dash, cols), rtol=1e-12)


def _export(dash):
    from twomass_app.views import ExportView

    return ExportView(dash.store)


def test_a_map_done_before_its_submit_returns_leaves_the_button_free(dash, monkeypatch):
    """The page notes its map as running before it queues it: noted after, a map that was
    already done stayed "running" for good (its button disabled, every later click refused)."""
    from conftest import AtOnce
    from twomass_app import jobs, robustness_view

    monkeypatch.setattr(robustness_view, "MAPS", jobs.MapQueue(executor=AtOnce()))
    view = dash.robustness
    view.n.value = 10
    view.button.clicks += 1
    assert view.map is not None and view._job is None and view.button.disabled is False
