"""Controls, presets and the map tell the truth about the state, without a browser.

A widget value here is set the way Panel sets it when a message arrives from the browser
(``widget.value = ...``); the browser tests (test_app_screen, test_app_protocol) read the page.
"""
from __future__ import annotations

import math

import pytest

import twomass as tm
from _shown import assert_shown, columns_of


@pytest.fixture()
def dash():
    from twomass_app.dashboard import Dashboard

    return Dashboard()


def _c(dash, name):
    return dash.controls.items[name]


def _w(dash, name):
    """The widget holding a field's number (a plain control is its widget)."""
    c = _c(dash, name)
    return getattr(c, "widget", None) or getattr(c, "slider", None) or c


# -- a disabled control shows the value in use --------------------------------------------
@pytest.mark.parametrize("R0", [0.2, 1.0, 5.0, 20.0])
def test_the_r_slider_shows_p_while_r_is_left_to_the_design(dash, R0):
    dash.state.inertia_ratio = R0
    c = _c(dash, "slow_r")
    assert c.auto.value is True and c.slider.disabled is True
    assert c.slider.value == pytest.approx(1 + R0, rel=1e-12)          # r = p = 1 + R0, eq. (38)
    assert c.slider.start <= c.slider.value <= c.slider.end


def test_the_H_slider_shows_the_design_H(dash):
    c = _c(dash, "fast_H")
    assert c.slider.disabled is True
    assert c.slider.value == pytest.approx(0.8 * math.sqrt(5), rel=1e-12)    # Hori, eq. (20)
    dash.state.param.update(gamma1=3.0, gamma2=2.5)
    assert c.slider.value == pytest.approx(dash.state.scenario().design("fast").H, rel=1e-12)
    assert c.slider.value != pytest.approx(0.8 * math.sqrt(5), rel=1e-3)


def test_unchecking_auto_starts_the_slider_from_the_value_in_use(dash):
    dash.state.inertia_ratio = 2.0
    c = _c(dash, "slow_r")
    c.auto.value = False                                     # as the browser sends it
    assert dash.state.slow_r == pytest.approx(3.0)           # p = 1 + 2, not the last slider value
    assert c.slider.disabled is False


@pytest.mark.parametrize("query, name, shown", [
    ("torque_limit=-3", "torque_limit", 1e-6),               # clamped to the bound: shown so
    ("torque_limit=10", "torque_limit", 10.0),
    ("backlash=0.5", "backlash", 0.5),
    ("t_end=600&disturbance_time=500", "t_end", 600.0),
    ("ref_step=50", "ref_step", 50.0),
])
def test_a_link_value_outside_a_sliders_range_is_shown_as_it_is(dash, query, name, shown):
    dash.store.load_query(query)
    assert getattr(dash.state, name) == shown
    w = _w(dash, name)
    assert w.value == shown and w.start <= shown <= w.end


def test_no_torque_limit_says_off_on_the_disabled_slider(dash):
    dash.state.torque_limit = math.inf
    c = _c(dash, "torque_limit")
    assert c.off.value is True and c.slider.disabled is True
    assert c.slider.show_value is False and c.slider.label.endswith("(off)")
    dash.state.torque_limit = 0.8
    assert c.slider.value == 0.8 and c.slider.show_value and not c.slider.disabled


# -- a refused widget value ---------------------------------------------------------------
@pytest.mark.parametrize("name, attr, value, words", [
    ("err_JL", "widget", 0.7, "must be in [-0.5, 0.5]"),
    ("err_JL", "widget", float("nan"), "must be finite"),
    ("err_JL", "widget", None, "is empty"),
    ("inertia_ratio", "widget", 400.0, "must be in [0.05, 20]"),
    ("J_total", "widget", None, "is empty"),
    ("K_s", "widget", float("inf"), "must be finite"),
    ("gamma2", "widget", float("nan"), "is empty"),    # a number input maps NaN to None
    ("t_end", "widget", 10.0, "disturbance_time must be in"),            # cross-field
    ("slow_r", "slider", 3.0, "the slider is off"),                     # disabled
])
def test_a_refused_widget_value_names_the_control_and_puts_the_widget_back(dash, name, attr,
                                                                         value, words):
    from twomass_app.compat import client_change

    c = _c(dash, name)
    widget = getattr(c, attr, c)
    before, shown = dash.state.values(), widget.value
    time_data = dash.compare.figs["fast"].time.data["omega_L"]
    client_change(widget, value=value)           # as Panel handles the browser's message
    assert dash.state.values() == before
    assert widget.value == shown or (shown != shown and widget.value != widget.value)
    assert len(dash.store.notices) == 1 and dash.store.notices[0].startswith(c.label + ": ")
    assert words in dash.store.notices[0] and "link" not in dash.store.notices[0]
    assert dash.compare.figs["fast"].time.data["omega_L"] is time_data            # nothing recomputed


def test_the_next_good_change_clears_the_notice(dash):
    from twomass_app.compat import client_change

    client_change(_w(dash, "err_JL"), value=0.7)
    assert dash.notice.pane.visible
    client_change(_w(dash, "err_JL"), value=0.25)
    assert dash.state.err_JL == 0.25 and dash.store.notices == [] and not dash.notice.pane.visible


# -- the preset selector ------------------------------------------------------------------
def test_the_preset_selector_follows_the_state(dash):
    from twomass_app.views import CUSTOM, preset_values

    assert dash.preset.select.value == "Paper R0 = 1"               # the defaults are the paper's R0 = 1
    dash.preset.select.value = "Paper R0 = 5"
    assert dash.state.inertia_ratio == 5.0 and dash.preset.select.value == "Paper R0 = 5"
    dash.state.err_JL = -0.1                                 # leaves the preset
    assert dash.preset.select.value == CUSTOM
    dash.preset.select.value = "Paper R0 = 5"                       # the same preset again applies it
    assert dash.state.err_JL == 0.2 and dash.preset.select.value == "Paper R0 = 5"
    dash.state.param.update(**preset_values("Nominal (no error, backlash, limit)"))
    assert dash.preset.select.value == "Nominal (no error, backlash, limit)"   # reached without it


def test_a_preset_is_a_whole_state(dash):
    from twomass_app.views import preset_values

    dash.state.param.update(t_end=120.0, sample_time=0.01, gamma1=3.0, view="slow")
    dash.preset.select.value = "Paper R0 = 0.2"
    want = preset_values("Paper R0 = 0.2")
    assert {k: getattr(dash.state, k) for k in want} == want
    assert dash.state.view == "slow"                          # the layout is not part of it


# -- the robustness map says when it is out of date ---------------------------------------
def test_the_map_says_for_which_settings_it_was_computed(dash):
    view = dash.robustness
    view.n.value = 10
    view.compute_now()
    assert view.differences() == [] and not view.stale.visible
    dash.state.inertia_ratio = 3.0                            # an axis of the map: only the marker
    dash.state.err_JL = 0.1
    assert view.differences() == [] and not view.stale.visible
    assert view.point.data == {"x": [math.log10(3.0)], "y": [0.1]}
    dash.state.backlash = 0.03
    assert view.differences() == ["backlash = 0.01 (now 0.03)"]
    assert view.stale.visible and "backlash = 0.01 (now 0.03)" in view.stale.object
    assert all(r.glyph.global_alpha < 1 for r in view._images.values())
    view.axis.value = "err_Ks"
    assert "error axis load inertia error (now shaft stiffness error)" in view.differences()
    view.compute_now()
    assert view.differences() == [] and not view.stale.visible
    assert all(r.glyph.global_alpha == 1 for r in view._images.values())


def test_a_crafted_tap_outside_the_map_loads_nothing(dash):
    view = dash.robustness
    view.n.value = 10
    view.compute_now()
    before = dash.state.values()

    class Tap:
        def __init__(self, x, y):
            self.x, self.y = x, y
    for x, y in ((float("nan"), 0.0), (1e308, 0.0), (0.0, 1e308), (None, 0.0), ("a", 0.0)):
        view._tap("fast", Tap(x, y))
        assert dash.state.values() == before


def test_a_map_cell_click_goes_through_the_checked_path(dash):
    view = dash.robustness
    view.n.value = 10
    m = view.compute_now()

    class Tap:
        x, y = math.log10(m.inertia_ratio[2]), m.error[7]
    view._tap("slow", Tap())
    assert dash.state.inertia_ratio == pytest.approx(m.inertia_ratio[2], rel=1e-12)
    assert_shown(dash.compare.figs["slow"].time.data,
                 columns_of(tm.simulate(dash.state.scenario("slow"))))
