"""One test per shim of twomass_app.compat: each fails if the private API it relies on changes;
and the pinned versions, and no private Panel/Bokeh API outside compat.

The browser-marked tests serve a small app (tests/apps/debounce_app.py) or load BokehJS alone in
headless Chromium; that the dashboard installs the paint shim is checked in its page by
``test_app_browser.test_page_loads_clean_local_only_and_url_has_full_state``.
"""
import ast
import json
import logging
import re
import warnings
from pathlib import Path

import panel as pn
import pytest
from conftest import REPO_ROOT, serve_panel

BOKEH_JS = Path(pn.__file__).parents[1] / "bokeh" / "server" / "static" / "js" / "bokeh.min.js"


@pytest.fixture(scope="module")
def compat():
    from twomass_app import compat

    return compat


# -- pinned versions -------------------------------------------------------------------
def test_pins_are_the_tested_constraints(compat):
    pins = dict(re.findall(r"^(panel|bokeh)==(\S+)$",
                           (REPO_ROOT / "constraints.txt").read_text(), re.MULTILINE))
    assert pins == compat.PINNED


def test_installed_panel_and_bokeh_are_the_pinned_versions(compat):
    assert compat.version_mismatches() == {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compat.check_versions() == {}


def test_another_version_is_named_in_a_warning_and_the_log(compat, monkeypatch, caplog):
    real = compat.metadata.version
    monkeypatch.setattr(compat.metadata, "version",
                        lambda name: "9.9.9" if name == "bokeh" else real(name))
    with pytest.warns(compat.VersionWarning, match=r"bokeh 9\.9\.9 \(pinned 3\.9\.2\)"):
        assert compat.check_versions() == {"bokeh": ("3.9.2", "9.9.9")}
    assert any("tests/test_app_compat.py" in r.getMessage() for r in caplog.records
               if r.name == "twomass.app" and r.levelno == logging.WARNING)


# -- skip_server_debounce ----------------------------------------------------------------
def _handled_delays(base):
    """Server-side delay (ms) between a browser's value change arriving and the slider's watcher
    running, five changes per slider of tests/apps/debounce_app.py, over the Bokeh protocol."""
    from protocol_client import Session, find_models, run_in_thread

    async def go():
        s = Session(f"{base}/debounce_app", source="handled", slider_title="Panel default")
        await s.open()
        delays = {}
        try:
            for title in ("Panel default", "through compat"):
                (slider,) = find_models(s.doc, "Slider", title=title)
                for k in range(5):
                    await s.set_value(slider["id"], "value", round(0.1 + 0.1 * k, 2))
                    data = json.loads(await s.wait_patch(s._marker.pattern, 30))
                    entries = dict(data["events"][0]["data"]["entries"])
                    assert entries["slider"] == [title]
                    delays.setdefault(title, []).extend(entries["delay_ms"])
        finally:
            await s.close()
        return delays

    # on a loop of its own thread: Playwright's sync API may hold this thread's loop (the
    # session's browser fixture, once a browser test of the run has started it)
    return run_in_thread(go())


@pytest.mark.browser
def test_skip_server_debounce_handles_a_browser_change_without_panels_wait(compat):
    """Panel handles a browser's change 50 ms after it arrives (its debounce timer); a widget
    through the shim is handled at once, on the event loop's next turn."""
    with serve_panel("tests/apps/debounce_app.py", "debounce_app",
                     prefix="twomass_debounce_") as (base, _):
        delays = _handled_delays(base)
    assert min(delays["Panel default"]) >= 49, delays            # the timer is never early
    assert min(delays["through compat"]) < 25, delays            # no timer at all
    assert sorted(delays["through compat"])[2] < min(delays["Panel default"]) - 25, delays


def test_skip_server_debounce_says_where_to_look_when_the_api_is_gone(compat):
    class NoDebounce:
        pass

    with pytest.raises(AttributeError, match="twomass_app.compat"):
        compat.skip_server_debounce(NoDebounce())


def test_every_dashboard_control_skips_the_debounce(compat):
    from twomass_app.dashboard import Dashboard

    d = Dashboard()
    widgets = d.controls.widgets()
    assert len(widgets) >= 23
    default = pn.widgets.FloatSlider()._debounce
    assert default > 0 and all(w._debounce == 0 for w in widgets)


def test_every_tab_switch_and_choice_of_the_page_skips_the_debounce(compat):
    # a tab opening or a preset waited Panel's 50 ms before the server even looked at it
    from twomass_app.dashboard import MAIN_TABS, Dashboard

    d = Dashboard()
    for i in range(len(MAIN_TABS)):             # every view built
        d.main_tabs.active = i
    tabs = [d.main_tabs] + [c.tabs for c in d.compare.columns.values()]
    r = d.robustness
    choices = [d.preset.select, r.axis, r.n, r.metric]
    assert pn.layout.Tabs()._debounce > 0
    assert len(tabs) == 1 + 4               # the main tabs and each column's (fast, slow, notch, PI)
    assert [t._debounce for t in tabs + choices] == [0] * (len(tabs) + len(choices))


# -- nothing private outside compat ---------------------------------------------------------
def _private_names():
    """Private attribute names of Panel's and Bokeh's classes and of a few of their objects
    (instance attributes such as ``_models``), and of ``pn.state``, less the names param
    defines (param's own API)."""
    import inspect

    import bokeh.document
    import bokeh.models
    import param
    import panel.io
    import panel.layout
    import panel.pane
    import panel.reactive
    import panel.viewable
    import panel.widgets

    def private(obj):
        return {a for a in dir(obj) if a.startswith("_") and not a.startswith("__")}

    class View(pn.viewable.Viewer):
        def __panel__(self):
            return pn.Column()

    names = set()
    for obj in (pn.state, pn.widgets.FloatSlider(), pn.widgets.Select(options=["a"]),
                pn.widgets.FileDownload(), pn.Tabs(), pn.Column(), pn.pane.HTML(""), View(),
                bokeh.document.Document(), bokeh.models.ColumnDataSource()):
        names |= private(obj)
    for mod in (panel.io, panel.layout, panel.pane, panel.reactive, panel.viewable,
                panel.widgets, bokeh.document, bokeh.models):
        for obj in vars(mod).values():
            if inspect.isclass(obj) and obj.__module__.startswith(("panel", "bokeh")):
                names |= private(obj)
    params = private(param.Parameterized) | private(param.Parameter)
    for obj in vars(param).values():
        if inspect.isclass(obj) and issubclass(obj, param.Parameter):
            params |= private(obj)
    return names - params


def _private_uses(paths, private):
    """``file:line: obj._name`` for each private Panel/Bokeh name used in ``paths``
    (``self._name`` only counts where the file does not define ``_name`` itself), and each
    private BokehJS name in a JS string."""
    found = []
    for path in paths:
        text = path.read_text()
        tree = ast.parse(text)
        own = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef,
                                                                ast.AsyncFunctionDef))}
        own |= {t.attr for n in ast.walk(tree) if isinstance(n, (ast.Assign, ast.AugAssign,
                                                                  ast.AnnAssign))
                for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
                if isinstance(t, ast.Attribute)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in private:
                mine = isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")
                if not (mine and node.attr in own):
                    found.append(f"{path.name}:{node.lineno}: {ast.unparse(node)}")
        for js in ("Bokeh.require(", "InlineStyleSheet", "._update"):
            if js in text:
                found.append(f"{path.name}: {js}")
    return found


def test_no_private_panel_or_bokeh_api_outside_compat():
    """The app (app/, compat.py aside) and the benchmarks use no private Panel/Bokeh name."""
    private = _private_names()
    assert {"_debounce", "_process_property_change", "_rename", "_models", "_clicks"} <= private
    files = [p for p in sorted((REPO_ROOT / "app").rglob("*.py")) + sorted(
        (REPO_ROOT / "benchmarks").glob("*.py")) if p.name != "compat.py"]
    assert len(files) > 10
    assert _private_uses(files, private) == []


def test_the_private_api_check_reports_a_private_use(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import panel as pn\ns = pn.widgets.FloatSlider()\ns._debounce = 0\n"
                   "class V(pn.viewable.Viewer):\n    def f(self):\n        return self._models\n"
                   "    def _mine(self):\n        return self._mine\n"
                   "JS = 'Bokeh.require(\"core/dom\")'\n")
    assert _private_uses([bad], _private_names() | {"_mine"}) == [
        "bad.py:3: s._debounce", "bad.py:6: self._models", "bad.py: Bokeh.require("]


# -- the paint shim (BokehJS) --------------------------------------------------------------
_STYLE_WRITES = """() => {
  const {InlineStyleSheet} = Bokeh.require("core/dom");
  const sheet = new InlineStyleSheet(".a { color: red; }");
  const seen = new MutationObserver(() => {});
  seen.observe(sheet.el, {childList: true, characterData: true, subtree: true});
  sheet.replace(".a { color: red; }");            // the same text: what most paints write
  const same = seen.takeRecords().length;
  sheet.replace(".a { color: blue; }");
  const changed = seen.takeRecords().length;
  return [same, changed, sheet.el.textContent];
}"""


@pytest.mark.browser
def test_paint_shim_skips_only_style_rewrites_that_change_nothing(compat, browser):
    page = browser.new_page()
    warnings_ = []
    page.on("console", lambda m: warnings_.append(m.text) if m.type == "warning" else None)
    try:
        page.add_script_tag(path=str(BOKEH_JS))
        assert page.evaluate(_STYLE_WRITES) == [1, 1, ".a { color: blue; }"]   # BokehJS alone
        page.evaluate(f"() => {{ {compat.PAINT_SHIMS_JS} }}")
        assert page.evaluate(_STYLE_WRITES) == [0, 1, ".a { color: blue; }"]   # with the shim
        assert not any("paint shim" in w for w in warnings_), warnings_
    finally:
        page.close()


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
    # a Select without options (Panel's labels are then {}): any value is refused (the
    # Tolerances tab's failing samples before a run took one silently)
    empty = compat.guard_client_changes(pn.widgets.Select(options=[]),
                                        lambda p, v: refused.append((p, v)))
    assert empty._process_property_change({"value": "zzz"}) == {}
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
    assert [p for p, _ in refused] == ["value", "value", "value", "value", "active", "active",
                                       "active", "disabled", "start", "value"]


def test_guard_client_changes_refuses_a_toggle_groups_bad_indices(compat):
    """Panel 1.9.4's CheckButtonGroup maps ``active`` [-1] to the last option (Python's
    indexing) and raises for [7]; the guard refuses both, and a list of non-integers."""
    refused = []
    group = pn.widgets.CheckButtonGroup(options=["a", "b", "c"], value=["a"])
    assert group._process_property_change({"active": [-1]}) == {"value": ["c"]}   # unwrapped
    with pytest.raises(IndexError):
        group._process_property_change({"active": [7]})
    compat.guard_client_changes(group, lambda p, v: refused.append((p, v)))
    for bad in ([-1], [7], [1.5], ["1"], [True], None):
        assert group._process_property_change({"active": bad}) == {}, bad
    assert group._process_property_change({"active": [0, 2]}) == {"value": ["a", "c"]}
    assert group._process_property_change({"active": []}) == {"value": []}
    assert [v for _, v in refused] == [[-1], [7], [1.5], ["1"], [True], None]


def test_guard_client_changes_check_maps_or_refuses_the_value_panel_mapped(compat):
    refused = []

    def check(value):
        if value > 0.9:
            raise ValueError("above 0.9")
        return round(value, 2)
    slider = compat.guard_client_changes(pn.widgets.FloatSlider(start=0, end=1, value=0.5),
                                         lambda *a: refused.append(a), check)
    assert slider._process_property_change({"value": 0.30000000000000004}) == {"value": 0.3}
    assert slider._process_property_change({"value": 0.95}) == {}
    assert refused == [("value", 0.95, "above 0.9")]


def test_client_change_takes_panels_message_path_through_the_guard(compat):
    """What a browser's PATCH-DOC does to a widget: Bokeh property names, mapped by Panel
    (``active`` -> ``value``), refused by :func:`guard_client_changes` like a real message."""
    refused = []
    radio = compat.guard_client_changes(pn.widgets.RadioButtonGroup(options=["x", "y"]),
                                        lambda *a: refused.append(a))
    compat.client_change(radio, active=1)
    assert radio.value == "y" and refused == []
    compat.client_change(radio, active=5)
    assert radio.value == "y" and refused == [("active", 5)]
    slider = compat.guard_client_changes(pn.widgets.FloatSlider(start=0, end=1, value=0.5),
                                         lambda *a: refused.append(a))
    compat.client_change(slider, value=0.25)
    compat.client_change(slider, disabled=True)               # no browser sends it
    assert slider.value == 0.25 and not slider.disabled and refused[-1] == ("disabled", True)


def test_quiet_refused_client_values_keeps_other_errors_whole(compat):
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
    assert r.getMessage().startswith(
        "refused a client value: ValueError: failed to validate Slider")
    assert "ValueError" in r.getMessage()
    from bokeh.core.serialization import UnknownReferenceError
    r = record(UnknownReferenceError("p999"))             # a model id the document lacks
    assert r.exc_info is None and r.getMessage().startswith("refused a client message")
    r = record(ValueError("ButtonClick event only applies to button and menu button models"))
    assert r.exc_info is None
    r = record(ValueError("some bug in a callback"))       # not the client's fault: untouched
    assert r.exc_info is not None and r.levelno == logging.ERROR


# -- drop_panels_collection ------------------------------------------------------------
def test_drop_panels_collection_cancels_the_collection_panel_schedules_when_a_page_closes(
        compat):
    # Panel's server gives each session document its own destroy (panel.io.application):
    # destroying it schedules a full collection under PANEL_GC_TASK; the shim cancels it
    from functools import partial

    from bokeh.document import Document
    from panel.io.document import _destroy_document   # what Panel installs as doc.destroy

    assert compat.drop_panels_collection() is False   # nothing pending
    doc = Document()
    doc.destroy = partial(_destroy_document, doc)
    doc.destroy(None)
    try:
        assert compat.drop_panels_collection() is True   # it was pending, under that name
        assert compat.drop_panels_collection() is False  # and is gone
    finally:
        compat.drop_panels_collection()


# -- serialize_without_defaults ---------------------------------------------------------
def _whole_page_json(counting=None):
    """The JSON of a dashboard's document with every tab and sub-tab built, its model ids and
    default names renumbered in order of appearance (two builds of one page then compare
    equal), twice:
    a first pull and a second one (the first materializes unstable defaults).

    ``counting``: a list whose first item is set True during the pulls."""
    from bokeh.document import Document
    from twomass_app.dashboard import Dashboard

    doc = Document()
    dash = Dashboard()
    doc.add_root(dash.__panel__().get_root(doc))
    for k in range(len(dash.main_tabs)):
        dash.main_tabs.active = k
    for column in dash.compare.columns.values():
        for k in range(len(column.tabs)):
            column.tabs.active = k
    pulls = []
    for _ in range(2):
        if counting is not None:
            counting[0] = True
        text = json.dumps(doc.to_json(deferred=False), sort_keys=True)
        if counting is not None:
            counting[0] = False
        ids = {}
        # Bokeh's ids ("p1234") and Panel's default names ("Column00193") count up per process
        pulls.append(re.sub(r'"(p\d+|[A-Z]\w*?\d{5})"',
                            lambda m: '"#%d"' % ids.setdefault(m.group(1), len(ids)), text))
    return pulls, len(doc.models)


def test_serialize_without_defaults_gives_bokehs_json_and_skips_its_default_lookups(
        compat, monkeypatch):
    from bokeh.core.has_props import HasProps
    from bokeh.core.property import descriptors

    stock = compat._STOCK_QUERY or HasProps.query_properties_with_values
    monkeypatch.setattr(HasProps, "query_properties_with_values", stock)
    monkeypatch.setattr(compat, "_STOCK_QUERY", None)
    reads, counting = [], [False]
    real_default = descriptors.PropertyDescriptor._get_default
    monkeypatch.setattr(descriptors.PropertyDescriptor, "_get_default", lambda self, obj: (
        counting[0] and reads.append(1)) or real_default(self, obj))
    before, n_models = _whole_page_json(counting)
    stock_reads = len(reads)
    assert compat.serialize_without_defaults() is True
    assert compat.serialize_without_defaults() is False          # once
    reads.clear()
    after, n_after = _whole_page_json(counting)
    assert n_models == n_after > 800                              # every tab was built
    assert after == before                                        # first and second pull alike
    # in a pull the stock query computes every unset property's default (tens of thousands
    # here); the shim only those it has to read (unstable defaults: made on the first read,
    # then handed back from where Bokeh keeps them)
    assert stock_reads > 20000 and len(reads) < stock_reads / 2, (len(reads), stock_reads)


#: What KEYBOARD_JS finds in BokehJS's DOM (class names of the pinned version), counted in
#: the dashboard's page; then what it set.
_KEYBOARD_DOM = r"""() => {
  const all = [];
  (function walk(root) { for (const el of root.querySelectorAll('*')) {
    all.push(el); if (el.shadowRoot) walk(el.shadowRoot); } })(document);
  const n = sel => all.filter(el => el.matches && el.matches(sel)).length;
  return {
    headers: all.filter(el => el.matches && el.matches('.bk-header')
                        && el.querySelector('.bk-tab')).length,
    active_tabs: n('.bk-tab.bk-active'), handles: n('.noUi-handle'),
    titled: all.filter(el => el.matches && el.matches('.noUi-handle')
                       && (el.closest('.bk-input-group') || el.getRootNode())
                          .querySelector('.bk-slider-title')).length,
    checkboxes: n('input[type=checkbox]'),
    checkbox_texts: all.filter(el => el.matches && el.matches('input[type=checkbox]')
                               && el.parentNode.querySelector('.bk-label')).length,
    spins: n('.bk-spin-btn'), canvases: n('.bk-layer.bk-events'), cards: n('button.card-header'),
    // what the shim set
    tab_roles: n('.bk-tab[role=tab]'), named_handles: n('.noUi-handle[aria-label]'),
    named_boxes: n('input[type=checkbox][aria-label]'), quiet_spins: n('.bk-spin-btn[tabindex="-1"]'),
    headers_first: all.filter(el => el.matches && el.matches('.bk-header')
                              && el.querySelector('.bk-tab'))
      .every(h => Array.from(h.parentNode.children).find(c => c.tagName === 'DIV') === h),
  };
}"""


def test_keyboard_shim_finds_bokehs_dom_and_sets_what_it_should(compat, app_server, browser):
    # the class names KEYBOARD_JS relies on exist in the pinned BokehJS's page, and after
    # document_ready every tab, slider handle and checkbox has its role or name
    base, _ = app_server
    page = browser.new_page(viewport={"width": 1366, "height": 768})
    try:
        page.goto(f"{base}/app")
        page.wait_for_function("""() => window.Bokeh && Bokeh.documents.length > 0
            && !!Bokeh.documents[0].get_model_by_name('page_built')""", timeout=60_000)
        page.wait_for_function("() => window.__twomass_keyboard === true")
        from conftest import wait_until
        assert wait_until(lambda: page.evaluate(_KEYBOARD_DOM)["headers_first"], 30)
        d = page.evaluate(_KEYBOARD_DOM)
        assert d["headers"] == 3 and d["active_tabs"] == 3          # main tabs + two columns
        assert d["handles"] >= 12 and d["titled"] == d["handles"]
        assert d["checkboxes"] >= 3 and d["checkbox_texts"] == d["checkboxes"]
        assert d["spins"] >= 20 and d["canvases"] >= 4 and d["cards"] >= 3
        from twomass_app.compare_view import SUB_TABS
        from twomass_app.dashboard import MAIN_TABS
        # every tab header: the main tabs and the two columns' sub-tabs
        assert d["tab_roles"] == len(MAIN_TABS) + 2 * len(SUB_TABS)
        assert d["named_handles"] == d["handles"]
        assert d["named_boxes"] == d["checkboxes"] and d["quiet_spins"] == d["spins"]
    finally:
        page.close()


def test_keyboard_shim_is_installed_by_the_app():
    main = (REPO_ROOT / "app" / "main.py").read_text()
    assert 'js_on_event("document_ready", CustomJS(code=KEYBOARD_JS))' in main



# -- quiet_close_after_a_lost_ping ------------------------------------------------------
def test_a_close_after_the_keep_alive_let_the_connection_go_is_one_log_line(compat, monkeypatch):
    """Bokeh's keep-alive pings every client; a ping on a socket that has just died makes the
    server let the connection go (``BokehTornado._keep_alive`` -> ``client_lost`` ->
    ``detach_session``). When Tornado then reports the close, Bokeh's ``WSHandler.on_close``
    reads ``connection.session``, whose assert fails: "Uncaught exception GET /app/ws" and a
    traceback in the log (CI, three workers: ``test_no_traceback_in_the_server_log``)."""
    from types import SimpleNamespace

    from bokeh.server.connection import ServerConnection
    from bokeh.server.views.ws import WSHandler

    lost = []

    class Session:              # what a ServerConnection asks of its session
        def subscribe(self, connection):
            pass

        def unsubscribe(self, connection):
            pass

        def notify_connection_lost(self):
            lost.append(self)

    app = SimpleNamespace(client_lost=lambda connection: connection.detach_session())

    def handler():
        return SimpleNamespace(connection=ServerConnection(None, None, None, Session()),
                               close_code=None, close_reason=None, application=app)

    stock = compat._STOCK_ON_CLOSE or WSHandler.on_close
    pinged_out = handler()
    app.client_lost(pinged_out.connection)           # the ping found the socket closed
    with pytest.raises(AssertionError):
        stock(pinged_out)                            # Bokeh's own handler: the traceback
    monkeypatch.setattr(WSHandler, "on_close", stock)
    monkeypatch.setattr(compat, "_STOCK_ON_CLOSE", None)
    assert compat.quiet_close_after_a_lost_ping() is True
    assert compat.quiet_close_after_a_lost_ping() is False          # once
    WSHandler.on_close(pinged_out)                   # one log line, no exception
    assert lost == []
    attached = handler()                             # an ordinary close: Bokeh's own handler
    WSHandler.on_close(attached)
    assert len(lost) == 1 and attached.connection._session is None
