"""Exports of the dashboard without a browser: CSV, JSON parameters, gains, the HTML report.

Every export must hold exactly what compute() / the state hold; a parameter file is
validated like a shared link (field by field, notices, never an exception); the report is
one offline file (no script or stylesheet from any host).
"""
from __future__ import annotations

import base64
import csv
import gzip
import importlib
import io
import itertools
import json
import math
import re
from html.parser import HTMLParser

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import twomass as tm
from _shown import assert_shown

pytestmark = pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")


@pytest.fixture(scope="module")
def ex():
    return importlib.import_module("twomass_app.exports")


@pytest.fixture(scope="module")
def state_mod():
    return importlib.import_module("twomass_app.state")


@pytest.fixture(scope="module")
def compute_mod():
    return importlib.import_module("twomass_app.compute")


@pytest.fixture(scope="module")
def default_case(state_mod, compute_mod):
    s = state_mod.DashboardState()
    return s, compute_mod.compute(s)


@pytest.fixture(scope="module")
def other_case(state_mod, compute_mod):
    s = state_mod.DashboardState(inertia_ratio=0.2, err_JL=-0.3, backlash=0.02,
                                 torque_limit=math.inf, slow_r=0.8, t_end=30.0, view="slow")
    return s, compute_mod.compute(s)


def _csv_table(text):
    """Header and float columns of a time_csv text (comment lines skipped)."""
    rows = list(csv.reader(line for line in text.splitlines() if not line.startswith("#")))
    header, body = rows[0], rows[1:]
    cols = {name: np.array([float(r[i]) for r in body]) for i, name in enumerate(header)}
    return header, cols


# -- time responses --------------------------------------------------------------------
@pytest.mark.parametrize("case", ["default_case", "other_case"])
def test_time_csv_parses_back_to_exactly_the_computed_values(ex, compute_mod, case, request):
    _, res = request.getfixturevalue(case)
    text = ex.time_csv(res, query="x=1")
    lines = text.splitlines()
    assert lines[0].startswith("# twomass time responses; units: t [s]")
    assert "# parameters: ?x=1" in lines
    header, cols = _csv_table(text)
    signals = [c for c in res.time["fast"] if c not in ("t", "pi_omega_L", "pi_T_M")]
    assert set(compute_mod.TIME_COLUMNS) - {"t"} <= set(signals)
    want = ["t"] + [f"{o}_{c}" for o in ("fast", "slow") for c in signals] + ["pi_omega_L",
                                                                           "pi_T_M"]
    assert header == want
    np.testing.assert_array_equal(cols["t"], res.time["fast"]["t"])
    np.testing.assert_array_equal(cols["t"], res.time["slow"]["t"])
    for o in ("fast", "slow"):
        for c in signals:
            got, exp = cols[f"{o}_{c}"], np.asarray(res.time[o][c], dtype=float)
            assert got.shape == exp.shape
            assert np.array_equal(got, exp, equal_nan=True), f"{o}_{c}"   # bit for bit
    for c in ("pi_omega_L", "pi_T_M"):
        assert np.array_equal(cols[c], res.time["fast"][c], equal_nan=True)
    # the reading recipe of the docstring (numpy) gives the same
    arr = np.genfromtxt([ln for ln in lines if not ln.startswith("#")], delimiter=",", names=True)
    assert arr.dtype.names == tuple(want)
    assert np.array_equal(arr["fast_omega_L"], res.time["fast"]["omega_L"])


def test_time_csv_one_observer_and_units(ex, default_case):
    _, res = default_case
    header, cols = _csv_table(ex.time_csv(res, observers=("slow",)))
    assert header[0] == "t" and all(h.startswith(("slow_", "pi_")) for h in header[1:])
    assert np.array_equal(cols["slow_T_s"], res.time["slow"]["T_s"])
    assert set(ex.TIME_UNITS) >= {"t", "omega_M", "T_M", "d_hat"}
    with pytest.raises(ValueError):
        ex.time_csv(res, observers=("nope",))


# -- parameters ------------------------------------------------------------------------
def test_params_json_is_exactly_the_url_fields(ex, state_mod, default_case):
    state, _ = default_case
    text = ex.params_json(state.values())
    data = json.loads(text)
    assert list(data) == list(state_mod.QUERY_KEYS)
    assert data["slow_r"] == "p" and data["view"] == "both" and data["anti_windup"] is False
    assert data["torque_limit"] == tm.Scenario().torque_limit
    off = ex.params_json({**state.values(), "torque_limit": math.inf})
    assert json.loads(off)["torque_limit"] == "off"           # like the URL
    assert "Infinity" not in off and "NaN" not in off          # strict JSON
    values, notices = ex.params_from_json(text)
    assert notices == [] and values == state.values()


def test_params_round_trip_other_state(ex, other_case, state_mod):
    state, _ = other_case
    values, notices = ex.params_from_json(ex.params_json(state.values()))
    assert notices == [] and values == state.values()
    assert math.isinf(values["torque_limit"]) and values["slow_r"] == 0.8
    # and it is what the URL of the same state gives
    url_values, url_notices = state_mod.parse_query(state_mod.to_query(state.values()))
    assert url_notices == [] and url_values == values


def _field_strategy(state_mod, name):
    import param

    p = state_mod.DashboardState.param[name]
    if isinstance(p, param.Boolean):
        return st.booleans()
    if isinstance(p, param.Selector):
        return st.sampled_from(list(p.objects))
    if isinstance(p, param.Number):
        lo, hi = p.bounds
        finite_hi = hi if math.isfinite(hi) else 1e6
        s = st.floats(lo, finite_hi, allow_nan=False, allow_infinity=False)
        if not math.isfinite(hi):
            s = s | st.just(math.inf)
        if p.allow_None:
            s = s | st.none()
        return s
    return st.just(getattr(state_mod.DashboardState(), name))


@pytest.fixture(scope="module")
def states(state_mod):
    return st.fixed_dictionaries({k: _field_strategy(state_mod, k) for k in state_mod.QUERY_KEYS})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(data=st.data())
def test_params_round_trip_random_states(ex, state_mod, states, data):
    values = data.draw(states)
    try:
        state = state_mod.DashboardState(**values)
        state.scenario()
    except ValueError:
        assume(False)
    vals = state.values()
    text = ex.params_json(vals)
    back, notices = ex.params_from_json(text)
    assert notices == []
    assert back == vals
    for k in vals:     # exact: same type, same float bits
        assert type(back[k]) is type(vals[k]) or vals[k] is None, k
    # bytes (what FileInput delivers) give the same
    assert ex.params_from_json(text.encode()) == (back, [])


BAD_FILES = [
    ("not json", "not valid JSON"),
    ("{", "not valid JSON"),
    ('{"inertia_ratio": 1.0,}', "not valid JSON"),
    ("[1, 2]", "JSON object"),
    ('"inertia_ratio=1"', "JSON object"),
    ("null", "JSON object"),
    ("42", "JSON object"),
    (b"\xff\xfe\x00", "UTF-8"),
    ("[" * 40_000, "not valid JSON"),                          # deep nesting, under 64 kB
    ('{"view": "both", "x": "' + "a" * 70_000 + '"}', "64 kB"),  # oversized
    (b"{" + b" " * (64 * 1024) + b"}", "64 kB"),
    (12.5, "must be text"),
]


@pytest.mark.parametrize("text, words", BAD_FILES, ids=[f"bad{i}" for i in range(len(BAD_FILES))])
def test_bad_parameter_files_give_a_notice_and_no_values(ex, state_mod, text, words):
    values, notices = ex.params_from_json(text)
    assert values == {}                     # nothing to apply: the state stays as it is
    assert len(notices) == 1 and words in notices[0], notices
    assert notices[0].endswith("; nothing changed")


@pytest.mark.parametrize("text", ["", b"", "  \n "])
def test_an_empty_file_says_so(ex, text):
    assert ex.params_from_json(text) == ({}, ["the file is empty; nothing changed"])


def test_bad_fields_fall_back_one_by_one(ex, state_mod):
    defaults = state_mod.DashboardState().values()
    doc = {k: json.loads(ex.params_json(defaults))[k] for k in state_mod.QUERY_KEYS}
    doc.update(inertia_ratio=1e9, err_JL="abc", backlash=[0.1], view="sideways",
               anti_windup=1, slow_r=None, torque_limit="OFF")
    del doc["t_end"], doc["K_s"]
    text = json.dumps(doc)[:-1] + ', "extra": 3, "K_s": 2.0, "K_s": 3.0}'
    values, notices = ex.params_from_json(text)
    hi = state_mod.DashboardState.param["inertia_ratio"].bounds[1]
    assert values["inertia_ratio"] == hi                       # clamped, like a URL
    assert values["anti_windup"] is True                       # "1", like a URL
    assert values["slow_r"] is None                            # null / "p": r = p
    assert math.isinf(values["torque_limit"])                  # "OFF", like a URL
    # bad, doubled and missing fields are not in the values: they keep the state's values
    for k in ("err_JL", "backlash", "view", "K_s", "t_end"):
        assert k not in values, k
    assert set(values) == set(state_mod.QUERY_KEYS) - {"err_JL", "backlash", "view", "K_s",
                                                        "t_end"}
    joined = " | ".join(notices)
    for word in ("inertia_ratio", "err_JL", "backlash", "view", "'extra'", "K_s given 2 times"):
        assert word in joined, (word, notices)
    assert "using the default" not in joined
    assert len(notices) == 6
    # notices show user text only truncated and quoted (as for URLs)
    _, notes = ex.params_from_json(json.dumps({"view": "<b>" + "x" * 500}))
    assert all(len(n) < 300 for n in notes)


def test_non_finite_values_are_named_and_left_out(ex, state_mod):
    values, notices = ex.params_from_json('{"err_JM": NaN, "ref_step": Infinity, "err_JL": 0.3}')
    assert values == {"err_JL": 0.3}
    assert any("err_JM" in n and "not finite" in n for n in notices)
    assert any("ref_step" in n and "not finite" in n for n in notices)


# -- gains -----------------------------------------------------------------------------
@pytest.mark.parametrize("case", ["default_case", "other_case"])
def test_gains_csv_rows_equal_results_gains(ex, case, request):
    _, res = request.getfixturevalue(case)
    rows = list(csv.reader(io.StringIO(ex.gains_csv(res))))
    assert rows[0] == ["observer", "quantity", "value", "equation"]
    want = [[o, *map(str, r)] for o in ("fast", "slow") for r in res.gains[o]]
    assert rows[1:] == want
    assert any(r[1] == "Kp" for r in rows)


# -- HTML report -----------------------------------------------------------------------
class _Tags(HTMLParser):
    """Every tag with its attributes, plus the text of every <script> (parsed as CDATA)."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags, self.scripts, self._in_script, self.text = [], [], None, []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag == "script":
            self._in_script = (dict(attrs), [])

    def handle_endtag(self, tag):
        if tag == "script" and self._in_script is not None:
            self.scripts.append((self._in_script[0], "".join(self._in_script[1])))
            self._in_script = None

    def handle_data(self, data):
        if self._in_script is not None:
            self._in_script[1].append(data)
        else:
            self.text.append(data)


@pytest.fixture(scope="module")
def report(ex, default_case):
    state, res = default_case
    text = ex.html_report(state, res)
    print(f"\nreport size: {len(text.encode()) / 1024:.0f} kB")
    parser = _Tags()
    parser.feed(text)
    return text, parser


def test_report_is_standalone_and_offline(report):
    text, p = report
    assert text.lstrip().lower().startswith("<!doctype html>")
    assert len(text.encode()) < 3_000_000
    for tag, attrs in p.tags:
        if tag == "script":
            assert "src" not in attrs, attrs                 # every script is inlined
        if tag == "link":
            href = attrs.get("href", "")
            assert not re.match(r"\s*(https?:)?//", href), attrs
        for key in ("src", "href", "data", "srcset", "action", "poster"):
            v = attrs.get(key)
            assert v is None or not re.match(r"\s*(https?:)?//", v), (tag, attrs)
    assert not re.search(r"<(iframe|object|embed)\b", text, re.IGNORECASE)
    assert "@import" not in text and not re.search(r"url\(\s*['\"]?(https?:)?//", text)
    # BokehJS itself is in the page
    assert any("Bokeh" in s and len(s) > 500_000 for _, s in p.scripts)
    assert any("embed_items" in s for _, s in p.scripts)


def _doc_json(p):
    docs = [json.loads(s) for a, s in p.scripts if a.get("type") == "application/json"]
    assert len(docs) == 1
    (doc,) = docs[0].values()
    return doc


def _walk(obj):
    if isinstance(obj, dict):
        yield obj
        for v in obj.values():
            yield from _walk(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk(v)


def _decode(arr):
    """A Bokeh-serialized ndarray ({"type": "ndarray", ...}) as numpy."""
    array = arr["array"]
    buf = base64.b64decode(array["data"]) if isinstance(array, dict) else None
    if buf is None:
        return np.asarray(array, dtype=float)
    if buf[:2] == b"\x1f\x8b":                # Bokeh 3.9 gzips large buffers
        buf = gzip.decompress(buf)
    return np.frombuffer(buf, dtype=arr["dtype"])


def test_report_holds_the_figures_with_the_computed_data(report, default_case):
    _, res = default_case
    _, p = report
    doc = _doc_json(p)
    models = list(_walk(doc))
    names = {m.get("attributes", {}).get("name") for m in models if m.get("type") == "object"}
    for o in ("fast", "slow"):
        for n in (f"time_{o}", f"freq_{o}", f"poles_nominal_{o}", f"poles_real_{o}"):
            assert n in names, n
    figures = [m for m in models if m.get("name") == "Figure"]
    assert len(figures) == 20                      # 10 per observer (ObserverFigures.FIGURES)
    titles = {t["attributes"]["text"] for m in figures
              for t in [m["attributes"].get("title")] if isinstance(t, dict)}
    assert "fast observer: speeds" in titles and "slow observer: closed-loop poles" in titles
    assert "fast observer: Nyquist plot of L" in titles
    sources = {m["attributes"]["name"]: m["attributes"] for m in models
               if m.get("name") == "ColumnDataSource" and m.get("attributes", {}).get("name")}
    data = sources["time_slow"]["data"]
    entries = dict(data["entries"]) if isinstance(data, dict) and "entries" in data else data
    shown = {c: _decode(entries[c]) for c in ("t", "omega_L")}
    assert_shown(shown, res.time["slow"], ("omega_L",), rtol=1e-6, atol=1e-6)   # float32
    assert res.time["slow"]["omega_L"].dtype == np.float64     # results left alone


def test_report_has_parameters_gains_metrics_and_share_query(report, default_case, state_mod):
    state, res = default_case
    _, p = report
    body = " ".join(p.text)
    assert f"?{state_mod.to_query(state.values())}" in body
    for k in state_mod.QUERY_KEYS:
        assert k in body
        assert state_mod._format(k, state.values()[k]) in body
    for o in ("fast", "slow"):
        for quantity, value, eq in res.gains[o]:
            assert quantity in body and value in body
        assert res.verdict[o] in body
    for metric in ("overshoot", "settling_time", "iae"):
        assert metric in body
    assert "Parameters" in body and "Time responses" in body and "Closed-loop poles" in body


def test_report_of_an_invalid_combination_explains(ex, state_mod):
    state = state_mod.DashboardState(slow_r=100.0)        # r/p = 50: no slow design
    with pytest.raises(ValueError):
        state.scenario()
    text = ex.html_report(state)
    assert "Cannot compute this combination" in text
    assert "slow_r" in text and "100.0" in text
    assert "<script src" not in text


def test_report_from_values_dict(ex, other_case, state_mod):
    state, res = other_case
    a = ex.html_report(state.values(), res)
    assert f"?{state_mod.to_query(state.values())}".replace("&", "&amp;") in a


# -- Panel widgets ---------------------------------------------------------------------
_CLICKS = itertools.count(1)       # a browser sends its button's growing click count


def _download(button):
    from twomass_app.compat import client_change

    client_change(button, clicks=next(_CLICKS))          # what a click in the browser does
    assert button.data.startswith("data:")
    return base64.b64decode(button.data.split(",", 1)[1]).decode("utf-8")


def test_export_buttons_produce_the_files_on_click(ex, state_mod, default_case):
    import panel as pn

    state, res = default_case
    row = ex.export_buttons(lambda: state, lambda: res)
    assert isinstance(row, pn.Row)
    buttons = {b.filename: b for b in row.objects}
    assert set(buttons) == set(ex.FILENAMES.values())
    assert all(isinstance(b, pn.widgets.FileDownload) and b.callback and not b.embed
               for b in buttons.values())
    assert all(b.data is None for b in buttons.values())          # nothing before a click
    assert _download(buttons["twomass_params.json"]) == ex.params_json(state.values())
    assert _download(buttons["twomass_gains.csv"]) == ex.gains_csv(res)
    time_text = _download(buttons["twomass_time.csv"])
    assert time_text == ex.time_csv(res, query=state_mod.to_query(state.values()))
    report = _download(buttons["twomass_report.html"])
    assert report.startswith("<!DOCTYPE html>") and "time_fast" in report


def test_import_widget_applies_values_and_notices(ex, other_case):
    import panel as pn

    state, _ = other_case
    calls = []
    w = ex.import_widget(lambda values, notices, name: calls.append((values, notices, name)))
    assert isinstance(w, pn.widgets.FileInput) and w.accept == ".json"
    w.param.update(value=ex.params_json(state.values()).encode(), filename="lecture.json")
    assert calls == [(state.values(), [], "lecture.json")]
    w.param.update(value=b"{broken", filename="broken.json")
    assert len(calls) == 2 and calls[1][0] == {} and "not valid JSON" in calls[1][1][0]
    assert calls[1][2] == "broken.json"
