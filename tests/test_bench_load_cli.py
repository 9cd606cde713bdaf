"""benchmarks/bench_load.py refuses unbounded or malformed flags with a usage error (exit 2),
before it starts any server."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("args, message", [
    (["--think", "-1"], "argument --think: -1 is outside [0, 60]"),
    (["--think", "nan"], "argument --think: nan is outside [0, 60]"),
    (["--think", "soon"], "argument --think: 'soon' is not a number"),
    (["--ks", "1,abc"], "argument --ks: 'abc' is not an integer"),
    (["--ks", "0"], "argument --ks: 0 is outside [1, 200]"),
    (["--ks", "1,1000"], "argument --ks: 1000 is outside [1, 200]"),
    (["--changes", "2.5"], "argument --changes: '2.5' is not an integer"),
    (["--changes", "0"], "argument --changes: 0 is outside [1, 1000]"),
    (["--soak", "-3"], "argument --soak: -3 is outside [0, 100000]"),
])
def test_bad_flags_are_usage_errors(args, message):
    _assert_usage_error("bench_load.py", args, message)


def _assert_usage_error(script, args, message):
    """``benchmarks/<script> <args>``: exit 2 with ``message`` on stderr, no traceback."""
    out = subprocess.run([sys.executable, f"benchmarks/{script}", *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_good_flags_parse_to_their_values():
    import bench_load

    assert bench_load._ks("1,10,30") == [1, 10, 30]
    assert bench_load._bounded(float, 0.0, 60.0)("2.5") == 2.5
    assert bench_load._bounded(int, 0, 100_000)("0") == 0


# -- benchmarks/bench_class.py (the class-load benchmark): flags and report, no servers -------
@pytest.mark.parametrize("args, message", [
    (["--duration", "5"], "argument --duration: 5 is outside [10, 600]"),
    (["--sessions", "0"], "argument --sessions: 0 is outside [1, 200]"),
    (["--maps", "x"], "argument --maps: 'x' is not an integer"),
    (["--heavy", "6"], "argument --heavy: 6 is outside [0, 5]"),
    (["--sessions", "4", "--maps", "4"], "--maps 4 + --heavy 1 exceed --sessions 4"),
    (["--duration", "20", "--ramp", "20"], "--ramp 20 must be shorter than --duration 20"),
    (["--heavy-query", "t_end=1000 ; rm"], "--heavy-query: only a plain query"),
    (["--rss-limit-mb", "nan"], "argument --rss-limit-mb: nan is outside [50, 65536]"),
])
def test_bench_class_bad_flags_are_usage_errors(args, message):
    _assert_usage_error("bench_class.py", args, message)


def test_bench_class_defaults_are_the_class_of_issue_12():
    import bench_class

    a = bench_class.parse_args([])
    assert (a.sessions, a.maps, a.heavy, a.duration) == (30, 5, 1, 90.0)
    assert a.heavy_query is None and a.rss_limit_mb == bench_class.RSS_LIMIT_MB
    a = bench_class.parse_args(["--duration", "30", "--sessions", "8", "--maps", "2",
                                "--heavy", "0", "--heavy-query", "t_end=5&K_s=2"])
    assert (a.duration, a.sessions, a.maps, a.heavy, a.heavy_query) == (30.0, 8, 2, 0,
                                                                       "t_end=5&K_s=2")


def _run(ordinary, visits, errors=(), maps=(), heavy=()):
    import bench_class

    r = bench_class.Run()
    r.lat["ordinary"] = list(ordinary)
    r.lat["heavy"] = list(heavy)
    r.map_times = list(maps)
    r.visits = list(visits)
    r.errors = list(errors)
    return r


def _report(idle, load, alive=True, rss=300.0, logs=()):
    import bench_class

    args = bench_class.parse_args([])
    args.heavy_query = "t_end=1000&K_s=1"
    return bench_class.report(idle, load, alive_ok={"app process 1": alive, "nginx": True},
                              rss_peak_mb={"app process 1": rss}, rss_idle_mb={"app process 1": 250},
                              rss_limit_mb=1024, log_lines=list(logs), args=args)


def test_bench_class_report_passes_within_the_limits():
    idle = _run([0.1] * 19 + [0.2], [1.0, 1.2, 1.1])
    load = _run([0.15] * 19 + [0.5], [1.5, 2.1], maps=[3.0], heavy=[4.0])
    lines, ok = _report(idle, load)
    text = "\n".join(lines)
    assert ok and lines[-1] == "RESULT: PASS"
    assert "PASS  ordinary p95: 500 ms under the class vs 200 ms idle = 2.50x (limit 3x" in text
    assert "PASS  new visitor's page: slowest of 2 under the class 2100 ms vs idle median " \
           "1100 ms = 1.91x (limit 2x)" in text
    assert "PASS  RSS per process: peak app process 1 300 MB (limit 1024 MB each)" in text
    assert "PASS  processes alive: 2 of 2 alive" in text
    assert "PASS  errors: 0 in sessions/visitors, 0 in the server logs (limit 0)" in text


def test_bench_class_report_fails_each_criterion_and_names_it():
    idle = _run([0.1] * 20, [1.0])
    load = _run([0.1] * 18 + [0.4, 0.4], [2.5], errors=["ordinary session 3: TimeoutError: "])
    lines, ok = _report(idle, load, alive=False, rss=2000.0, logs=["app1.log: Traceback ... X"])
    text = "\n".join(lines)
    assert not ok and lines[-1] == "RESULT: FAIL"
    for name in ("errors", "processes alive", "ordinary p95", "new visitor's page",
                 "RSS per process"):
        assert f"FAIL  {name}:" in text
    assert "ordinary session 3: TimeoutError" in text and "app1.log: Traceback ... X" in text
    assert "(dead: app process 1)" in text


def test_bench_class_report_without_samples_fails_not_raises():
    lines, ok = _report(_run([], []), _run([], []))
    assert not ok and "FAIL  ordinary p95" in "\n".join(lines)


def test_bench_class_helpers(tmp_path):
    import random

    import bench_class

    assert bench_class.pct([3, 1, 2, 4], 0.5) == 3 and bench_class.pct([], 0.95) != 0
    walk = bench_class._values(random.Random(0), -0.3, 0.3, 0.03, 0.21)
    vals = [next(walk) for _ in range(200)]
    assert vals[0] != 0.21 and all(a != b for a, b in zip(vals, vals[1:]))
    assert all(-0.3 <= v <= 0.3 for v in vals)
    (tmp_path / "app1.log").write_text(
        "2026 WebSocket connection opened\n"
        "2026 notice: Load inertia error: err_JL must be finite\n"
        "Traceback (most recent call last):\n  File \"x\", line 1\nValueError: boom\n")
    (tmp_path / "error.log").write_text("2026 [warn] 1#1: buffered\n2026 [error] 1#1: upstream\n")
    lines = bench_class.log_errors(tmp_path)
    assert lines == ["app1.log: Traceback ... ValueError: boom", "nginx: 2026 [error] 1#1: upstream"]
    assert bench_class.alive(__import__("os").getpid())


def test_bench_class_heaviest_link_is_at_the_step_cap():
    import importlib

    import bench_class
    import twomass as tm
    from urllib.parse import parse_qsl

    query, steps, cap = bench_class.heaviest_query()
    q = {k: float(v) for k, v in parse_qsl(query)}
    assert q["t_end"] == tm.scenario.BOUNDS["t_end"][1] and steps <= cap
    sim = importlib.import_module("twomass.simulate")
    count = getattr(sim, "simulation_steps", None) or (lambda s: sim._steps(s, 2001))
    stiffer = tm.Scenario(**{**q, "K_s": q["K_s"] * 1.05})
    try:
        assert count(stiffer) > cap          # a little stiffer is over the cap: the heaviest
    except ValueError:
        pass                                 # ... or refused outright


def test_protocol_client_finds_panel_models_and_empty_sources():
    import protocol_client as pc

    doc = {"roots": [{"type": "object", "name": "panel.models.widgets.Button", "id": "b1",
                      "attributes": {"label": "Compute maps"}},
                     {"type": "object", "name": "Button", "id": "b2",
                      "attributes": {"label": "Copy link"}}]}
    assert [m["id"] for m in pc.find_models(doc, "Button", label="Compute maps")] == ["b1"]
    assert len(pc.find_models(doc, "Button")) == 2
    nd = {"type": "ndarray", "array": {}, "shape": [2001], "dtype": "float64"}
    assert pc._has_rows({"type": "map", "entries": [["t", nd]]})
    assert not pc._has_rows({"type": "map", "entries": [["t", {**nd, "shape": [0]}]]})
    assert not pc._has_rows({"type": "map", "entries": [["t", []]]})
    assert not pc._has_rows({"type": "map", "entries": []})


def test_bench_class_log_errors_counts_repeats(tmp_path):
    import bench_class

    (tmp_path / "app1.log").write_text("".join(
        f"2026-12-16 08:19:24,77{i} E-1001 (BAD_COLUMN_NAME): Glyph refers to nonexistent "
        f"column name. : x='t', y='{y}' {{renderer: GlyphRenderer(id='p16{i}', ...)}}\n"
        for i, y in enumerate(("T_s", "T_M", "T_s"))))
    (lines,) = bench_class.log_errors(tmp_path)
    assert "E-1001 (BAD_COLUMN_NAME)" in lines and lines.endswith("(3x)")
