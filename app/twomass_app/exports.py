"""Downloads and uploads of the dashboard: time responses, parameters, gains, a standalone report.

The pure functions need no Panel (only Bokeh for :func:`html_report`):

- :func:`time_csv` - the simulated time responses of :attr:`compute.Results.time` as CSV;
- :func:`params_json` / :func:`params_from_json` - the full parameter set (exactly the URL
  fields, :data:`state.QUERY_KEYS`) as a JSON object, and back with the same field-by-field
  validation and notices as a shared link (:func:`state.parse_query`);
- :func:`gains_csv` - the gains tables of both observers;
- :func:`html_report` - one offline HTML file (BokehJS inlined, no CDN) with every plot, the
  gains, the metrics, the parameters and the share query.

:func:`export_buttons` and :func:`import_widget` wrap them in Panel widgets (Panel is imported
only when they are called).
"""
from __future__ import annotations

import csv
import dataclasses
import html
import io
import json
import math
import time
from collections.abc import Callable, Mapping

import numpy as np

import twomass as tm
from twomass.measurement import MAX_BYTES

from .compute import OBSERVERS, PAPER, Results, compute
from .state import QUERY_KEYS, DashboardState, _format, parse_query, to_query

__all__ = ["FILENAMES", "MAX_JSON_BYTES", "TIME_UNITS", "export_buttons", "gains_csv",
           "html_report", "import_widget", "params_from_json", "params_json", "time_csv",
           "uploaded"]

#: Largest parameter file accepted by :func:`params_from_json` (bytes, UTF-8).
MAX_JSON_BYTES = 64 * 1024
#: Unit of every time-response column (consistent units: SI if the plant is in SI).
TIME_UNITS = {"t": "s", "omega_ref": "rad/s", "omega_M": "rad/s", "omega_L": "rad/s",
              "T_M": "N m", "T_s": "N m", "d_hat": "N m", "theta": "rad", "pi_omega_L": "rad/s",
              "pi_T_M": "N m"}
#: The PI baseline's columns (the same simulation for both observers: written once).
PI_COLUMNS = ("pi_omega_L", "pi_T_M")
FILENAMES = {"time": "twomass_time.csv", "params": "twomass_params.json",
             "gains": "twomass_gains.csv", "report": "twomass_report.html"}


def _num(v) -> str:
    """Shortest text that parses back to the same float64 (``inf``/``nan`` as numpy reads them)."""
    return repr(float(v))


# -- time responses -----------------------------------------------------------------------
def time_csv(results: Results, observers=PAPER, *, query: str | None = None) -> str:
    """The time responses as CSV text.

    Parameters
    ----------
    results : compute.Results
        ``results.time[observer]`` holds the columns of :data:`compute.TIME_COLUMNS` plus
        ``pi_omega_L`` and ``pi_T_M``.
    observers : sequence of str, optional
        Which observers (``"fast"``, ``"slow"``), in column order.
    query : str, optional
        The share query of the state; written as a ``# parameters: ?...`` comment line.

    Returns
    -------
    str
        Comment lines starting with ``#`` (units, parameters), then one header row and one
        row per sample: ``t`` (shared; per-observer ``<obs>_t`` columns only if the grids
        differ), ``<obs>_omega_ref, <obs>_omega_M, <obs>_omega_L, <obs>_T_M, <obs>_T_s,
        <obs>_d_hat, <obs>_theta`` (every other column of ``results.time[obs]``, in its order) per
        observer and ``pi_omega_L, pi_T_M`` (plain PI baseline, the same for both) once.
        Values are written with ``repr``, so they parse back to the same float64: e.g.
        ``pandas.read_csv(f, comment="#")`` or ``numpy.genfromtxt([l for l in
        text.splitlines() if not l.startswith("#")], delimiter=",", names=True)``.
    """
    observers = tuple(observers)
    if not observers or any(o not in results.time for o in observers):
        raise ValueError(f"observers must be some of {tuple(results.time)}, got {observers!r}")
    ts = [np.asarray(results.time[o]["t"]) for o in observers]
    shared = all(t.shape == ts[0].shape and np.array_equal(t, ts[0]) for t in ts[1:])
    names, cols = [], []
    if shared:
        names.append("t")
        cols.append(ts[0])
    for o, t in zip(observers, ts):
        if not shared:
            names.append(f"{o}_t")
            cols.append(t)
        for c in [c for c in results.time[o] if c != "t" and c not in PI_COLUMNS]:
            names.append(f"{o}_{c}")
            cols.append(np.asarray(results.time[o][c]))
    for c in PI_COLUMNS:
        names.append(c)
        cols.append(np.asarray(results.time[observers[0]][c]))
    n = max(len(c) for c in cols)
    if any(len(c) != n for c in cols):
        raise ValueError("time columns differ in length")
    out = io.StringIO()
    units = ", ".join(f"{c} [{u}]" for c, u in TIME_UNITS.items())
    out.write(f"# twomass time responses; units: {units} (consistent units; SI if the plant "
              "is in SI)\n")
    out.write("# columns: t, then <observer>_<signal> per observer, pi_* = plain PI baseline\n")
    if query is not None:
        out.write(f"# parameters: ?{query}\n")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(names)
    lists = [c.tolist() for c in cols]
    for row in zip(*lists):
        w.writerow([_num(v) for v in row])
    return out.getvalue()


# -- parameters -----------------------------------------------------------------------------
def _json_value(name, value):
    """The URL text of a field (state._format) as a JSON value: finite numbers and booleans
    native, everything else (``"off"``: no torque limit, ``"p"``: slow r = p, the view) as
    the URL's text."""
    if isinstance(value, bool):
        return value
    text = _format(name, value)
    if isinstance(value, (int, float)):
        try:
            number = float(text)
        except ValueError:
            return text
        if math.isfinite(number):
            return number
    return text


def params_json(state_values: Mapping) -> str:
    """The full parameter set as a JSON object (exactly the URL fields, in URL order).

    Parameters
    ----------
    state_values : mapping
        ``DashboardState.values()`` (every key of :data:`state.QUERY_KEYS`).

    Returns
    -------
    str
        Pretty-printed JSON; numbers as JSON numbers (``repr`` precision, so they round-trip),
        ``anti_windup`` as a boolean, ``torque_limit`` ``"off"`` when there is no limit and
        ``slow_r`` ``"p"`` for r = p, as in the URL (:func:`state.to_query`).
    """
    missing = [k for k in QUERY_KEYS if k not in state_values]
    if missing:
        raise KeyError(f"state values lack {', '.join(missing)}")
    return json.dumps({k: _json_value(k, state_values[k]) for k in QUERY_KEYS}, indent=1,
                      ensure_ascii=False, allow_nan=False) + "\n"


class _Pairs(list):
    """Key/value pairs of one JSON object (keeps duplicate keys visible)."""


def _as_text(value):
    """A JSON value as the URL text state._parse_value reads; None if it is not a scalar."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if value is None:
        return ""
    return None


def params_from_json(text) -> tuple[dict, list[str]]:
    """Parameter values from a JSON parameter file, field by field, never raising.

    Each value is turned into its URL text and checked by :func:`state.parse_query` (so a
    file is validated exactly like a shared link: clamped into bounds or ignored, with a
    notice); unknown keys, duplicates and non-scalar values get notices too. A file that
    cannot be read (not UTF-8, not JSON, not an object, too large) gives no values at all.

    Parameters
    ----------
    text : str or bytes
        The file content (at most :data:`MAX_JSON_BYTES` bytes of UTF-8).

    Returns
    -------
    values, notices : dict, list of str
        ``values`` holds only the file's valid fields (``slow_r`` None for r = p,
        ``torque_limit`` inf for no limit); the caller keeps every other field as it is and
        checks the combination (``Store.apply``). ``notices`` names everything that
        was not taken as given, and says when nothing could be read.
    """
    nothing = "; nothing changed"
    try:
        if isinstance(text, (bytes, bytearray, memoryview)):
            raw = bytes(text)
        elif isinstance(text, str):
            raw = text.encode("utf-8", errors="surrogatepass")
        else:
            return {}, [f"the content must be text, not {type(text).__name__}{nothing}"]
        if not raw.strip():
            return {}, [f"the file is empty{nothing}"]
        if len(raw) > MAX_JSON_BYTES:
            return {}, [f"the file is {len(raw) / 1024:.0f} kB, more than "
                        f"{MAX_JSON_BYTES // 1024} kB{nothing}"]
        decoded = raw.decode("utf-8-sig")
        data = json.loads(decoded, object_pairs_hook=_Pairs, parse_constant=lambda c: c)
    except UnicodeDecodeError as exc:
        return {}, [f"not UTF-8 text ({exc.reason}){nothing}"]
    except (ValueError, RecursionError) as exc:
        reason = exc.msg if isinstance(exc, json.JSONDecodeError) else type(exc).__name__
        where = (f" (line {exc.lineno}, column {exc.colno})"
                 if isinstance(exc, json.JSONDecodeError) else "")
        return {}, [f"not valid JSON: {reason}{where}{nothing}"]
    if not isinstance(data, _Pairs):
        kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null",
                int: "a number", float: "a number"}.get(type(data), type(data).__name__)
        return {}, [f"must hold a JSON object, not {kind}{nothing}"]
    grouped: dict[str, list] = {}
    for key, value in data:
        grouped.setdefault(key, []).append(value)
    notices: list[str] = []
    query: dict[str, list[str]] = {}
    for key, vals in grouped.items():
        texts = [_as_text(v) for v in vals]
        if key in QUERY_KEYS and len(vals) == 1 and texts[0] is None:
            kind = "an object" if isinstance(vals[0], _Pairs) else "an array"
            notices.append(f"{key} is {kind}, not a single value; kept as it is")
            continue
        query[key] = ["" if t is None else t for t in texts]
    values, parse_notes = parse_query(query)
    notices += [n.replace("using the default", "kept as it is") for n in parse_notes]
    return values, notices


# -- gains ----------------------------------------------------------------------------------
def gains_csv(results: Results, observers=PAPER) -> str:
    """The gains tables (``compute.gains_table``) of the observers as CSV.

    Returns
    -------
    str
        Header ``observer,quantity,value,equation`` and one row per entry of
        ``results.gains[observer]``, in order; values are the formatted texts the dashboard
        shows (UTF-8: ω, γ, ∞).
    """
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["observer", "quantity", "value", "equation"])
    for o in observers:
        for quantity, value, eq in results.gains.get(o, []):
            w.writerow([o, quantity, value, eq])
    return out.getvalue()


# -- standalone report ----------------------------------------------------------------------
_REPORT_STYLE = """
<style>
  body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0 1.5em 2em;
         color: #222; height: auto !important; }
  h1 { font-size: 1.5em; margin: 0.8em 0 0.2em; } h2 { font-size: 1.2em; margin: 1.2em 0 0.4em; }
  table { border-collapse: collapse; margin: 0.3em 0 0.8em; font-size: 0.9em; }
  th, td { border: 1px solid #ccc; padding: 2px 8px; text-align: left; vertical-align: top; }
  th { background: #f2f2f2; } td.num { font-family: ui-monospace, monospace; }
  .tables { display: flex; flex-wrap: wrap; gap: 1.5em; } .tables > div { flex: 1 1 28em; }
  code, .query { font-family: ui-monospace, monospace; font-size: 0.85em; word-break: break-all; }
  .warn { background: #fff3cd; border: 1px solid #e0c36c; padding: 0.5em 1em; }
  .muted { color: #666; font-size: 0.85em; }
</style>
"""
_REPORT_TEMPLATE = """
{% block postamble %}""" + _REPORT_STYLE + """{% endblock %}
{% block contents %}
{{ header }}
{% for section, heading in sections %}
{% if heading %}<h2>{{ heading }}</h2>{% endif %}
{{ embed(roots[section]) }}
{% endfor %}
{{ footer }}
{% endblock %}
"""
_SECTIONS = (("time", "Time responses", ("speed", "torque")),
             ("freq", "Frequency responses", ("plant_mag", "plant_phase", "closed")),
             ("poles", "Closed-loop poles", ("pole_fig",)))
_LABELS = {"fast": "Fast observer (resonance ratio control)", "slow": "Slow observer",
           "notch": "PI + notch (the drive vendors' baseline)", "pi": "Plain PI"}


def _table(header, rows, num_cols=()) -> str:
    e = html.escape
    head = "".join(f"<th>{e(str(h))}</th>" for h in header)
    cell = ('<td class="num">{}</td>', "<td>{}</td>")
    body = "".join("<tr>" + "".join(cell[i not in num_cols].format(e(str(c)))
                                    for i, c in enumerate(r)) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _param_rows(values: dict):
    rows = []
    for k in QUERY_KEYS:
        p = DashboardState.param[k]
        rows.append((k, p.label or k, _format(k, values[k]), p.doc or ""))
    return rows


def _metric_text(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "∞" if math.isinf(v) else f"{v:.6g}"
    return str(v)


def _legended(fig):
    """The figure under its HTML legend (the dashboard draws legends outside the canvas)."""
    from bokeh.layouts import column
    from bokeh.models import Div

    from .figures import legend_html

    legend = legend_html(fig)
    if "<svg" not in legend:
        return fig
    return column(Div(text=legend), fig, sizing_mode="stretch_width")


def _report_figures(results: Results, observers):
    """Fresh figures (own ranges and sources) filled the way the dashboard fills its own.

    Returns ``[(section, heading, rows of figures)]``: one row per kind of plot, one figure
    per observer; plots that ObserverFigures gains later land in a last "More plots" section.
    """
    from .figures import ObserverFigures, RangeFitter, shared_ranges

    # float32 time data: the plots do not need more, and the report is smaller
    compact = dataclasses.replace(results, time={
        o: {k: np.asarray(v, dtype=np.float32) for k, v in cols.items()}
        for o, cols in results.time.items()})
    ranges = shared_ranges()
    RangeFitter(ranges).fit(compact)
    figs = {}
    for o in observers:
        figs[o] = ObserverFigures(o, ranges)
        figs[o].update(compact)
    plots = {o: {k: _legended(getattr(f, k)) for k in ObserverFigures.FIGURES}
             for o, f in figs.items()}
    sections = []
    for name, heading, attrs in _SECTIONS:
        rows = [[plots[o][a] for o in observers if a in plots[o]] for a in attrs]
        sections.append((name, heading, [r for r in rows if r]))
    known = {a for _, _, attrs in _SECTIONS for a in attrs}
    others = dict.fromkeys(a for o in observers for a in plots[o] if a not in known)
    if others:
        sections.append(("more", "More plots",
                         [[plots[o][a] for o in observers if a in plots[o]] for a in others]))
    return [s for s in sections if s[2]]


def _inline_resources():
    """BokehJS inlined, and nothing else: once an app has loaded Panel's extensions, Bokeh's
    ``INLINE.js_files`` also lists Panel's served (relative-URL) scripts, which a file opened
    from disk cannot load and the report does not need."""
    from bokeh.resources import Resources

    class _Inline(Resources):
        @property
        def js_files(self):
            return []

        @property
        def css_files(self):
            return []

        def clone(self, *, components=None):
            return _Inline(mode="inline", components=components)

    return _Inline(mode="inline")


def html_report(state, results: Results | None = None, observers=None, *,
                title: str = "twomass report: fast vs slow disturbance observer") -> str:
    """A standalone, offline HTML report of one state.

    Parameters
    ----------
    state : DashboardState or mapping
        The state (or its ``values()``); its figures are computed afresh with
        :func:`compute.compute` unless ``results`` (for this same state) is given.
    results : compute.Results, optional
        Already computed results of ``state`` (saves computing them again).
    observers : sequence of str, optional
        Observer columns to include (both by default, whatever the view).
    title : str, optional
        Page title.

    Returns
    -------
    str
        One HTML page: the share query, the parameter table, gains, metrics and verdicts of
        each observer, and new Bokeh figures (time responses, frequency responses, poles;
        linked zoom) embedded with ``bokeh.embed.file_html`` and ``bokeh.resources.INLINE``,
        so it needs no network. If the state is an invalid combination the page says why and
        holds the parameters only.
    """
    from bokeh.embed import file_html
    from bokeh.layouts import column, row

    if isinstance(state, DashboardState):
        values = state.values()
    else:
        values = dict(state)
        state = DashboardState(**{k: values[k] for k in QUERY_KEYS if k in values})
        values = state.values()
    observers = tuple(PAPER if observers is None else observers)
    query = to_query(values)
    e = html.escape
    error = None
    if results is None:
        try:
            results = compute(state)
        except ValueError as exc:
            error = str(exc)
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    parts = [f"<h1>{e(title)}</h1>",
             f"<p class='muted'>Generated {e(stamp)} by twomass {e(tm.__version__)}. Open the "
             "same state in the dashboard by appending this query to its address "
             "(e.g. <code>http://localhost:5006/app</code>):</p>",
             f"<p class='query' id='share-query'>?{e(query)}</p>"]
    if error is not None:
        parts.append(f"<p class='warn'>Cannot compute this combination: {e(error)}</p>")
    else:
        blocks = []
        for o in observers:
            rows = list(results.gains.get(o, []))
            verdict = results.verdict.get(o, "")
            m = results.metrics.get(o, {})
            pi = results.metrics.get("pi", {})
            metric_rows = [(k, _metric_text(v), _metric_text(pi.get(k, ""))) for k, v in m.items()]
            blocks.append(
                f"<div><h2>{e(_LABELS.get(o, o))}</h2>"
                + _table(("quantity", "value", "paper / note"), rows, num_cols=(1,))
                + f"<p>{e(verdict)}</p>"
                + _table(("metric", o, "plain PI"), metric_rows, num_cols=(1, 2)) + "</div>")
        parts.append("<div class='tables'>" + "".join(blocks) + "</div>")
    parts.append("<h2>Parameters</h2>" + _table(("field", "name", "value", "note"),
                                                 _param_rows(values), num_cols=(2,)))
    header = "\n".join(parts)
    footer = ("<p class='muted'>Plots: BokehJS is inlined, the page works offline. "
              "Time responses are stored as float32.</p>")
    if error is not None:
        from bokeh.models import Div
        roots = [Div(text="", name="empty")]
        sections = [("empty", "")]
    else:
        built = _report_figures(results, observers)
        roots, sections = [], []
        for name, heading, rows in built:
            layout = column([row(r, sizing_mode="stretch_width") for r in rows],
                            sizing_mode="stretch_width", name=name)
            roots.append(layout)
            sections.append((name, heading))
    return file_html(roots, _inline_resources(), title, template=_REPORT_TEMPLATE,
                     template_variables={"header": header, "footer": footer,
                                         "sections": sections})


# -- Panel widgets ----------------------------------------------------------------------------
def export_buttons(get_state: Callable[[], DashboardState],
                   get_results: Callable[[], Results | None]):
    """Four download buttons whose content is produced on click.

    Parameters
    ----------
    get_state : callable
        Returns the current DashboardState.
    get_results : callable
        Returns the current compute.Results (or None: they are computed from the state).

    Returns
    -------
    panel.Row
        ``pn.widgets.FileDownload`` buttons (``callback=`` form) for the time responses (CSV),
        the parameters (JSON), the gains (CSV) and the HTML report.
    """
    import panel as pn

    def _results():
        res = get_results()
        return compute(get_state()) if res is None else res

    def _text(s):
        return io.StringIO(s)

    def time_file():
        return _text(time_csv(_results(), query=to_query(get_state().values())))

    def params_file():
        return _text(params_json(get_state().values()))

    def gains_file():
        return _text(gains_csv(_results()))

    def report_file():
        return _text(html_report(get_state()))

    specs = [("time", "Time responses (CSV)", time_file),
             ("params", "Parameters (JSON)", params_file),
             ("gains", "Gains (CSV)", gains_file),
             ("report", "Report (HTML)", report_file)]
    buttons = [pn.widgets.FileDownload(callback=cb, filename=FILENAMES[k], label=label,
                                       color="default", embed=False, auto=True, width=170)
               for k, label, cb in specs]
    from .layout import WRAP_CSS, touch

    return pn.Row(*map(touch, buttons), name="exports", stylesheets=[WRAP_CSS])


#: Installed once per page: a file chosen in the import box that is larger than ``limit`` is
#: never sent (Bokeh sends a file in one websocket message; above 20 MB the server closes the
#: connection and the page is dead). The browser clears the box and reports the file's name
#: and size in ``report`` (a ColumnDataSource) instead; the server says so in a notice.
#: Largest file the browser sends, per file input (its ``accept``): parameter files, and the
#: Identify tab's measurements (:data:`twomass.measurement.MAX_BYTES`).
UPLOAD_LIMITS = {".json": MAX_JSON_BYTES, ".csv": MAX_BYTES}

UPLOAD_GUARD_JS = """
if (!window.__twomass_upload_guard) {
  window.__twomass_upload_guard = true;
  document.addEventListener('input', (ev) => {
    const el = ev.composedPath()[0];
    if (!(el instanceof HTMLInputElement) || el.type !== 'file' || !(el.accept in limits)) { return; }
    const limit = limits[el.accept];
    const big = Array.from(el.files || []).find((f) => f.size > limit);
    if (big === undefined) { return; }
    const root = el.getRootNode();
    // the change event that follows must not reach the widget (it would upload the file)
    root.addEventListener('change', (e) => { e.stopImmediatePropagation(); }, {capture: true, once: true});
    el.value = '';
    report.data = {name: [String(big.name).slice(0, 200)], size: [big.size], accept: [el.accept]};
  }, true);
}
"""


def refused_upload(data) -> str | None:
    """The notice for a file the browser did not send (``UPLOAD_GUARD_JS``'s report), checked
    as any client value is: None when ``data`` is not such a report."""
    try:
        (name,), (size,) = data["name"], data["size"]
        (accept,) = data.get("accept", [".json"])
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    if not isinstance(name, str) or isinstance(size, bool) or not isinstance(size, (int, float)) \
            or not 0 < size < 1e15 or accept not in UPLOAD_LIMITS:
        return None
    limit = UPLOAD_LIMITS[accept]
    shown = f"{limit // 1024} kB" if limit < 1e6 else f"{limit / 1e6:g} MB"
    return (f"In the file {name[:80]!r}: the file is {size / 1e6:.1f} MB, more than "
            f"{shown}; it was not sent and nothing changed")


def uploaded(widget, data):
    """The file a FileInput's new ``value`` holds: ``(bytes, name or None)``, or None when
    nothing was chosen (the value cleared). Panel reads an empty file as no value (then the
    file's name is set); with ``multiple=True`` set by someone, the first file."""
    name = widget.filename
    if data is None and not (isinstance(name, str) and name):
        return None
    if data is None:
        data = b""
    if isinstance(data, list):
        data = data[0] if data else b""
        name = name[0] if isinstance(name, list) and name else None
    return data, (name if isinstance(name, str) and name else None)


def import_widget(apply_values: Callable[[dict, list, str | None], None]):
    """A file input for a parameter file written by :func:`params_json`.

    Parameters
    ----------
    apply_values : callable
        Called as ``apply_values(values, notices, filename)`` with the result of
        :func:`params_from_json` and the file's name (None if the browser sent none) whenever
        a file is chosen.

    Returns
    -------
    panel.widgets.FileInput
        ``accept=".json"``; the upload is parsed on the server (never raises) and the
        input is cleared afterwards, so loading the same file again applies it again.
    """
    import panel as pn

    from .compat import guard_client_changes

    from .layout import touch

    widget = touch(pn.widgets.FileInput(accept=".json", multiple=False,
                                        label="Parameter file (.json)"))

    def _on_upload(event):
        chosen = uploaded(widget, event.new)
        if chosen is None:
            return
        data, name = chosen
        values, notices = params_from_json(data)
        try:
            apply_values(values, notices, name)
        finally:
            widget.clear()     # empty the browser's input: the same file can be loaded again

    def _refused(prop, raw):           # a tampered upload (not base64, a foreign property)
        try:
            apply_values({}, [f"the upload could not be read ({prop}); nothing changed"], None)
        finally:
            widget.clear()

    guard_client_changes(widget, _refused)
    widget.param.watch(_on_upload, "value")
    return widget
