"""One test per shim of twomass_app.compat: each fails if the private API it relies on changes.

The paint shim (BokehJS ``InlineStyleSheet._update``) is checked in the page by
``test_app_browser.test_page_loads_clean_local_only_and_url_has_full_state``.
"""
import panel as pn
import pytest


@pytest.fixture(scope="module")
def compat(app_on_path):
    from twomass_app import compat

    return compat


def test_skip_server_debounce_sets_panels_private_debounce(compat):
    w = pn.widgets.FloatSlider(start=0, end=1, value=0.5)
    assert w._debounce == 50                  # Panel's own default, the value the shim replaces
    assert compat.skip_server_debounce(w) is w
    assert w._debounce == compat.SERVER_DEBOUNCE_MS


def test_skip_server_debounce_says_where_to_look_when_the_api_is_gone(compat):
    class NoDebounce:
        pass

    with pytest.raises(AttributeError, match="twomass_app.compat"):
        compat.skip_server_debounce(NoDebounce())


def test_every_dashboard_control_skips_the_debounce(compat, app_on_path):
    from twomass_app.dashboard import Dashboard

    d = Dashboard()
    widgets = [w for c in d.controls.items.values()
               for w in (getattr(c, "widget", None), getattr(c, "slider", None),
                         getattr(c, "auto", None), getattr(c, "off", None)) if w is not None]
    assert len(widgets) >= 23
    assert all(w._debounce == compat.SERVER_DEBOUNCE_MS for w in widgets)


def test_no_private_panel_or_bokehjs_api_outside_compat(app_on_path):
    """The private names the shims use appear in compat.py only."""
    from pathlib import Path

    app = Path(app_on_path)
    for path in app.rglob("*.py"):
        if path.name == "compat.py":
            continue
        text = path.read_text()
        for private in ("._debounce", "Bokeh.require(", "InlineStyleSheet"):
            assert private not in text, (path, private)


def test_guard_client_changes_drops_what_panel_cannot_map_or_no_browser_sends(compat):
    """Panel 1.9.4's Select/RadioButtonGroup/Tabs/Spinner raise in _process_property_change for
    such values, and take any property a client sends (disabled, start)."""
    refused = []
    select = pn.widgets.Select(options=["a", "b"], value="a")
    with pytest.raises(ValueError):
        select._process_property_change({"value": "zzz"})     # the private API, unwrapped
    compat.guard_client_changes(select, lambda p, v: refused.append((p, v)))
    assert select._process_property_change({"value": "zzz"}) == {}
    assert select._process_property_change({"value": ""}) == {}
    assert select._process_property_change({"value": "b"}) == {"value": "b"}
    # a Select with {label: value} options: the browser sends the value (Bokeh's options are
    # (value, label) pairs), which must be taken (the docker check's metric change was refused)
    metric = compat.guard_client_changes(
        pn.widgets.Select(options={"ω_L overshoot": "overshoot", "IAE": "iae"}),
        lambda p, v: refused.append((p, v)))
    assert metric._process_property_change({"value": "iae"}) == {"value": "iae"}
    assert metric._process_property_change({"value": "IAE"}) == {}   # a label is not sent
    radio = pn.widgets.RadioButtonGroup(options=["x", "y"])
    assert radio._process_property_change({"active": -1}) == {"value": "y"}   # unwrapped: last
    compat.guard_client_changes(radio, lambda p, v: refused.append((p, v)))
    assert radio._process_property_change({"active": 7}) == {}
    assert radio._process_property_change({"active": -1}) == {}
    assert radio._process_property_change({"active": 1}) == {"value": "y"}
    tabs = pn.Tabs(("a", pn.pane.HTML("a")), ("b", pn.pane.HTML("b")))
    assert tabs._process_property_change({"active": 99}) == {"active": 99}   # raises later
    compat.guard_client_changes(tabs, lambda p, v: refused.append((p, v)))
    assert tabs._process_property_change({"active": 99}) == {}
    assert tabs._process_property_change({"active": 1}) == {"active": 1}
    slider = pn.widgets.FloatSlider(start=0, end=1, value=0.5)
    assert slider._process_property_change({"disabled": True}) == {"disabled": True}
    compat.guard_client_changes(slider, lambda p, v: refused.append((p, v)))
    assert slider._process_property_change({"disabled": True}) == {}
    assert slider._process_property_change({"start": float("nan")}) == {}
    assert slider._process_property_change({"value": 10 ** 400}) == {}
    assert slider._process_property_change({"value": 0.25}) == {"value": 0.25}
    assert [p for p, _ in refused] == ["value", "value", "value", "active", "active", "active",
                                       "disabled", "start", "value"]


def test_quiet_refused_client_values_keeps_other_errors_whole(compat):
    import logging

    compat.quiet_refused_client_values()
    compat.quiet_refused_client_values()                # once per process, however often called
    logger = logging.getLogger("bokeh.server.protocol_handler")
    assert sum(isinstance(f, compat._RefusedClientValue) for f in logger.filters) == 1

    def record(exc):
        try:
            raise exc
        except Exception:
            import sys
            info = sys.exc_info()
        r = logging.LogRecord(logger.name, logging.ERROR, __file__, 1,
                              "error handling message\n message: %r \n error: %r", ("m", exc), info)
        assert logger.filters[0].filter(r)
        return r

    r = record(ValueError("failed to validate Slider(id='p1', ...).value: expected Real"))
    assert r.exc_info is None and r.levelno == logging.WARNING
    assert r.getMessage().startswith("refused a client value: ValueError: failed to validate Slider")
    assert "ValueError" in r.getMessage()
    from bokeh.core.serialization import UnknownReferenceError
    r = record(UnknownReferenceError("p999"))             # a model id the document lacks
    assert r.exc_info is None and r.getMessage().startswith("refused a client message")
    r = record(ValueError("ButtonClick event only applies to button and menu button models"))
    assert r.exc_info is None
    r = record(ValueError("some bug in a callback"))       # not the client's fault: untouched
    assert r.exc_info is not None and r.levelno == logging.ERROR
