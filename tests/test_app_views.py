"""The dashboard as views on one store: what each view shows follows the store, a hidden tab
joins the page when it is opened, and ended sessions do not stall the event loop."""
from __future__ import annotations

import math

import pytest

import twomass as tm
from _shown import assert_shown, columns_of


@pytest.fixture()
def dash():
    from twomass_app.dashboard import Dashboard

    return Dashboard()


# -- tabs join the document when opened -----------------------------------------------------
def test_a_hidden_tab_joins_the_document_when_it_is_opened(dash):
    from bokeh.document import Document
    from twomass_app.dashboard import MAIN_TABS

    doc = Document()
    doc.add_root(dash.__panel__().get_root(doc))
    models = len(doc.models)
    fast = dash.compare.columns["fast"]
    assert not fast.figs.built("freq") and not any(b.objects for b in dash.boxes.values())
    fast.tabs.active = 1                              # opened: its figures and data go
    dash.compare._on_tab(type("Event", (), {"new": 1})())
    assert fast.boxes["freq"].objects and len(doc.models) > models
    w = fast.figs.freq.data["w"]
    assert len(w) == 400 and w[0] == pytest.approx(1e-2, rel=1e-12)   # ω grid (J, K_s = 1)
    for i, name in enumerate(MAIN_TABS[1:], 1):
        dash.main_tabs.active = i
        assert len(dash.boxes[name].objects) == 1 and name in dash.views
    assert dash.store.variants is not None            # computed while its tab was open


# -- views follow the store -------------------------------------------------------------------
def test_the_gains_tables_show_the_store_results_of_each_change(dash):
    from twomass_app.tables import gains_html, gains_rows

    for R0 in (0.5, 4.0):
        dash.state.inertia_ratio = R0
        res = dash.store.results
        for o in ("fast", "slow"):
            want = gains_html(o, gains_rows(res.gains[o], res.metrics[o], res.metrics["pi"],
                                            res.verdict[o], res.notes[o]))
            assert dash.compare.columns[o].gains.pane.object == want
        # the fast design's K of the new R0, eq. (9): K = (H^2 - 1)/R0 with H = 0.8·√5
        assert f">{(0.8 ** 2 * 5 - 1) / R0:.5g}<" in dash.compare.columns["fast"].gains.pane.object


def test_the_view_switch_recomputes_nothing(dash):
    res = dash.store.results
    data = dash.compare.figs["fast"].time.data["omega_L"]
    for view in ("fast", "slow", "both"):
        dash.state.view = view
        assert dash.store.results is res
        assert dash.compare.figs["fast"].time.data["omega_L"] is data
    assert dash.compare.columns["fast"].layout.visible and dash.compare.columns["slow"].layout.visible


def test_a_link_is_applied_before_the_first_computation(monkeypatch):
    from twomass_app import store as store_mod
    from twomass_app.dashboard import Dashboard

    computed = []
    real = store_mod.compute_scenarios
    monkeypatch.setattr(store_mod, "compute_scenarios",
                        lambda scen: computed.append(scen["fast"].inertia_ratio) or real(scen))
    d = Dashboard(query="inertia_ratio=3&err_JL=-0.1")
    assert computed == [3.0]                          # once, for the link's state
    sim = tm.simulate(d.state.scenario("fast"))
    assert_shown(d.compare.figs["fast"].time.data, columns_of(sim))


def test_the_store_refuses_a_value_its_parameter_cannot_hold():
    from twomass_app.state import DashboardState

    s = DashboardState()
    for name, bad in (("err_JL", math.nan), ("err_JL", True), ("K_s", math.inf),
                      ("torque_limit", math.nan), ("inertia_ratio", 0.0)):
        with pytest.raises(ValueError):
            setattr(s, name, bad)
    s.torque_limit = math.inf                         # "off" is a value of the torque limit
    assert s.torque_limit == math.inf and s.err_JL == 0.2


def test_nothing_in_the_page_is_a_panel_link(dash):
    # a Panel link (jslink, js_on_click) anywhere in the page makes Panel walk the whole
    # document for links on every layout change, e.g. on every tab opening
    from panel.links import Callback, Link

    for column in dash.compare.columns.values():
        for g in ("freq", "poles", "cdm"):
            column.build(g)
    for i in range(1, len(dash.main_tabs)):
        dash.main_tabs.active = i
    objects = dash.__panel__().select()
    linked = [o for o in objects if o in Link.registry or o in Callback.registry]
    assert objects and linked == []


def test_sessions_ending_together_share_one_garbage_collection(monkeypatch):
    # a full collection holds the event loop for a few hundred ms with pages alive: a class
    # ending its sessions together must not pay it once per session
    import gc

    from twomass_app import dashboard

    runs, timers = [], []

    class Loop:
        def call_later(self, delay, fn):
            timers.append((delay, fn))

    monkeypatch.setattr(gc, "collect", lambda: runs.append(1))
    release = dashboard._Release()
    for _ in range(25):                      # 25 sessions end in one sweep
        release.request(Loop())
    assert len(timers) == 1 and timers[0][0] == dashboard.RELEASE_DELAY_S and runs == []
    timers[0][1]()
    assert runs == [1] and not release.pending
    release.request(Loop())                  # a later session: a collection of its own
    assert len(timers) == 2
