"""Class load on nginx + 2 processes: a class changes parameters while some compute maps.

Run:  python benchmarks/bench_class.py [--duration 90] [--sessions 30] [--maps 5] [--heavy 1]

The layout is deploy/cluster.sh's (nginx with sticky sessions in front of 2 ``panel serve``
processes, as benchmarks/bench_load.py starts it); every session speaks the real Bokeh websocket
protocol (benchmarks/protocol_client.py). Two phases:

1. **Idle.** A new visitor's page is timed ``--visits`` times, one at a time (``GET /app``,
   websocket, document pulled with the time responses' data in it), then ``--idle-sessions``
   sessions make ``--idle-changes`` slider changes each with ``--think`` s pauses: the idle
   update latency (p50, p95).
2. **Class.** ``--sessions`` sessions open their pages over the first ``--ramp`` s and change
   sliders with ``--think`` s pauses (uniform 0.5-1.5 x) until ``--duration`` s have passed.
   ``--maps`` of them also open the "Robustness map" tab (``Tabs.active``) and press "Compute
   maps" (a ``button_click`` event), wait for the maps, make two slider changes and press it
   again; ``--heavy`` of them open the heaviest link the bounds allow (:func:`heaviest_query`)
   and change its "Load torque step" slider (with ``--heavy-hold``: only keep it open). The
   rest are the *ordinary* sessions. A new visitor's page is timed ``--visits`` times during
   the load; every process's RSS is sampled from /proc every 0.5 s.

An update's latency is counted from when the student meant to make the change (:class:`Pace`):
a stalled page does not make its student pause, so a stall shows in the p95 instead of merely
thinning the samples. The heavy link is opened once the class has opened its pages.

Criteria (PASS/FAIL each; exit code 0 if all pass, 1 if any fails, 2 for a usage error, 130 /
143 on Ctrl-C / SIGTERM): 0 errors (every session's and visitor's, and tracebacks/errors in the
servers' and nginx's logs); every process alive at the end (the app processes and nginx, by
PID, checked while the class is still connected); p95 of the ordinary sessions' update latency
<= 3 x the idle p95; the slowest new visitor's page during the load <= 2 x the idle median; every
app process's peak RSS <= ``--rss-limit-mb`` (default 1024 MB: two processes and nginx in a
2 GB machine or container). Loopback only; bounded (``--duration``, each action has a timeout);
every process started is stopped at the end, also on failure, Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import random
import re
import signal
import statistics
import sys
import time
from pathlib import Path

from bench_load import THINK, _bounded, cluster_state
from protocol_client import Session, find_models, page_time

#: a page that shows this did not take the link as given
LINK_REFUSED = re.compile(r"Cannot compute this combination|In the link:")
LIMIT_P95 = 3.0          # class p95 of the ordinary sessions / idle p95
LIMIT_PAGE = 2.0         # slowest new visitor's page under load / idle median
RSS_LIMIT_MB = 1024      # per app process (stated bound; --rss-limit-mb)
TIMEOUT = 60.0           # one update or page of an ordinary session
HEAVY_TIMEOUT = 180.0    # the heavy link's page or update
MAP_TIMEOUT = 180.0      # press "Compute maps" -> both maps arrived
#: server log lines that are errors (the app's notices are logged at INFO, named "notice:")
LOG_ERROR = re.compile(r"Traceback|\bERROR\b|[Ee]rror handling message|Exception in|"
                       r"Error running application handler|Uncaught exception|terminating|"
                       r"Segmentation fault|Aborted|Killed|\bE-\d{4} \(")   # E-1001: Bokeh validation
NGINX_ERROR = re.compile(r"\[(error|crit|alert|emerg)\]")
#: the defaults of the sliders the sessions move (err_JL, disturbance_step)
ERR_JL, DISTURBANCE = 0.2, 0.5


# -- measurements -------------------------------------------------------------------------
def pct(values, q: float) -> float:
    """The q-quantile as bench_load reports it (sorted[int(q n)]); nan when empty."""
    v = sorted(values)
    if not v:
        return float("nan")
    return v[min(len(v) - 1, int(q * len(v)))]


def rss_kb(pid: int) -> int | None:
    """VmRSS of one process (kB), or None when it is gone."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def log_errors(state_dir) -> list[str]:
    """Error lines in the servers' logs (``app1.log``... and nginx's ``error.log``), each kind
    once, with a count when it recurs (timestamps and model ids do not make a new kind)."""
    found = _log_error_lines(state_dir)
    counts: dict[str, int] = {}
    first: dict[str, str] = {}
    for line in found:
        code = re.search(r"\bE-\d{4} \(\w+\)", line)     # a Bokeh validation error: its code
        key = code.group(0) if code else re.sub(
            r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+ |id='p\d+'|\b\d+#\d+", "", line)
        counts[key] = counts.get(key, 0) + 1
        first.setdefault(key, line)
    return [first[k] + (f"  ({counts[k]}x)" if counts[k] > 1 else "") for k in first]


def _log_error_lines(state_dir) -> list[str]:
    out = []
    for log in sorted(Path(state_dir).glob("app*.log")) + [Path(state_dir, "error.log")]:
        try:
            lines = log.read_text(errors="replace").splitlines()
        except OSError:
            continue
        for i, line in enumerate(lines):
            if log.name == "error.log":
                if NGINX_ERROR.search(line):
                    out.append(f"nginx: {line.strip()}"[:240])
                continue
            if "notice:" in line or not LOG_ERROR.search(line):
                continue
            if "Traceback" in line:   # name the exception: the traceback's last line
                tail = next((x for x in lines[i + 1:] if x and not x[0].isspace()), "")
                head = line[:line.index("Traceback")].strip()
                line = f"{head + ' ' if head else ''}Traceback ... {tail}"
            elif line[:1].isspace():
                continue
            out.append(f"{log.name}: {line.strip()}"[:240])
    return out


def heaviest_query() -> tuple[str, int, int]:
    """The heaviest link the bounds allow for the code being measured: ``(query, steps, cap)``.

    t_end at its bound, the smallest sample time it allows, and the largest K_s (3 significant
    digits, rounded down) whose simulation still fits the step cap of one run: the app's own
    (``twomass_app.state.MAX_RUN_STEPS``) where it has one, else twomass's ``MAX_STEPS``. A
    link beyond the cap is refused or shortened by the app, so it costs less, not more: on
    HEAD of 2026-12-16 (cap 2,000,000 steps) ``K_s = 1e6``, its bound, is refused outright and
    the heaviest is ``t_end=1000&K_s=79700&sample_time=0.005`` (the sampled controller costs
    more than continuous control).
    """
    import importlib
    import math

    import twomass as tm
    from twomass.scenario import BOUNDS, MAX_SAMPLES

    sim = importlib.import_module("twomass.simulate")   # the module (the package exports
                                                        # a function of that name)

    cap = sim.MAX_STEPS
    with contextlib.suppress(Exception):      # the app's budget, if it has one
        from twomass_app import state as app_state
        cap = min(cap, int(getattr(app_state, "MAX_RUN_STEPS", cap)))
    steps = getattr(sim, "simulation_steps", None) or (lambda s: sim._steps(s, 2001))
    t_end = BOUNDS["t_end"][1]
    period = t_end / MAX_SAMPLES

    def work(k_s):
        try:
            return steps(tm.Scenario(t_end=t_end, K_s=k_s, sample_time=period))
        except ValueError:
            return math.inf

    lo, hi = BOUNDS["K_s"]
    if work(hi) <= cap:
        k_s = hi
    else:
        for _ in range(80):                  # steps grow with K_s: bisect on a log scale
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if work(mid) <= cap else (lo, mid)
        e = 10.0 ** (math.floor(math.log10(lo)) - 2)
        k_s = float(f"{math.floor(lo / e) * e:.3g}")
    return f"t_end={t_end:g}&K_s={k_s:g}&sample_time={period:g}", work(k_s), cap


class Run:
    """What one class run collects (all on one event loop, no locks)."""

    def __init__(self):
        self.lat = {"ordinary": [], "map": [], "heavy": []}   # update latencies (s)
        self.map_times: list[float] = []                      # click -> maps arrived (s)
        self.heavy_open: list[float] = []                     # heavy link's page (s)
        self.visits: list[float] = []                         # new visitors' pages (s)
        self.pages: list[float] = []                          # the class's own pages (s)
        self.errors: list[str] = []
        self.finished = 0                                     # sessions done acting

    def fail(self, who: str, exc: BaseException) -> None:
        self.errors.append(f"{who}: {type(exc).__name__}: {exc}"[:240])


def _values(rng, lo, hi, step, current):
    """An endless walk over slider values in [lo, hi], never the value it has (``current``,
    then the last one sent): an unchanged value would bring no update."""
    grid = [round(lo + step * i, 4) for i in range(int(round((hi - lo) / step)) + 1)]
    last = current
    while True:
        v = rng.choice([x for x in grid if x != last])
        last = v
        yield v


class Pace:
    """When a student acts: a think pause (``think`` x uniform 0.5-1.5) after the last action
    was *meant* to happen, not after its answer came.

    So a page that stalls does not make its student act less (the closed loop of "change,
    wait, pause" would take few samples exactly while the server is stuck): once the answer
    comes, the changes the student meant to make meanwhile follow at once, and each update's
    latency is counted from the time it was meant (:attr:`at`), as wrk2 does.
    """

    def __init__(self, rng, think, stop_at):
        self.rng, self.think, self.stop_at = rng, think, stop_at
        self.at = time.perf_counter()

    def _pause(self):
        return self.think * self.rng.uniform(0.5, 1.5)

    def restart(self, t=None):
        """The next action a pause after ``t`` (now): after a wait the student chose."""
        self.at = (time.perf_counter() if t is None else t) + self._pause()

    def advance(self):
        """The next action a pause after the last one was meant."""
        self.at += self._pause()

    async def wait(self) -> bool:
        """Sleep until the next action is due; False when the class is over by then."""
        if self.at >= self.stop_at:
            return False
        await asyncio.sleep(max(0.0, self.at - time.perf_counter()))
        return True


async def student(run, who, url, rng, think, start, stop_at, hold, kind="ordinary",
                  maps=False, changes=None):
    """One student: open the page, change "Load inertia error" until the class ends (or
    ``changes`` times).

    With ``maps``: after the first change open the Robustness map tab, then press "Compute
    maps" and wait for both maps, make two changes, press it again, ... The update latencies
    go to ``run.lat[kind]`` (:class:`Pace`), the map times to ``run.map_times``.
    """
    await asyncio.sleep(start)
    s = Session(url)
    values = _values(rng, -0.3, 0.3, 0.03, ERR_JL)
    pace = Pace(rng, think, stop_at)
    try:
        try:
            t0 = time.perf_counter()
            await s.open(TIMEOUT)
            run.pages.append(time.perf_counter() - t0)
            pace.restart()
            n, button, marker = 0, None, None
            while (changes is None or n < changes) and await pace.wait():
                if maps and n % 3 == 1:
                    t0 = time.perf_counter()
                    await s.click(button)
                    await s.wait_patch(marker, MAP_TIMEOUT, fail="Cannot compute the maps")
                    run.map_times.append(time.perf_counter() - t0)
                    pace.restart()          # the student waited for the maps on purpose
                else:
                    await s.change(next(values), TIMEOUT)
                    run.lat[kind].append(time.perf_counter() - pace.at)
                    pace.advance()
                if maps and n == 0:         # the tab's content is built when it is first opened
                    patch = await s.open_tab("Robustness map", expect="Compute maps",
                                             timeout=TIMEOUT)
                    found = find_models(patch, "Button", label="Compute maps")
                    source = find_models(patch, "ColumnDataSource", name="robustness_fast")
                    if not found or not source:
                        raise RuntimeError("the Robustness map tab came without its button or map")
                    button = found[0]["id"]
                    marker = r'"model":\s*\{"id":\s*"%s"\},\s*"attr":\s*"data"' % source[0]["id"]
                    pace.restart()
                n += 1
        except Exception as exc:  # noqa: BLE001 - every failure is counted, not raised
            run.fail(who, exc)
        finally:
            run.finished += 1
        await hold.wait()              # every session stays open until the end
    finally:                           # (a cancelled session does not wait: Ctrl-C ends)
        await s.close()


async def heavy(run, who, url, query, rng, think, start, stop_at, hold, hold_only):
    """The heaviest link: open it (checked: taken as given), then change "Load torque step"."""
    await asyncio.sleep(start)
    s = Session(f"{url}?{query}", slider_title="Load torque step")
    values = _values(rng, 0.3, 0.7, 0.05, DISTURBANCE)
    try:
        try:
            t0 = time.perf_counter()
            await s.open(HEAVY_TIMEOUT)
            refused = LINK_REFUSED.search(json.dumps(s.doc))
            if refused:
                raise RuntimeError(f"the heavy link was not taken as given ({refused.group(0)!r})")
            await s.wait_data(HEAVY_TIMEOUT, fail=LINK_REFUSED.pattern)
            run.heavy_open.append(time.perf_counter() - t0)
            pace = Pace(rng, think, stop_at)
            pace.restart()
            while not hold_only and await pace.wait():
                run.lat["heavy"].append(await s.change(next(values), HEAVY_TIMEOUT))
                pace.restart()             # this student waits for each heavy update
        except Exception as exc:  # noqa: BLE001
            run.fail(who, exc)
        finally:
            run.finished += 1
        await hold.wait()
    finally:
        await s.close()


async def visitors(run, url, times, t0):
    """New visitors at the given offsets (s) from ``t0``: one page each, timed."""
    for i, at in enumerate(times):
        await asyncio.sleep(max(0.0, t0 + at - time.perf_counter()))
        try:
            run.visits.append(await page_time(url, TIMEOUT))
        except Exception as exc:  # noqa: BLE001
            run.fail(f"visitor {i + 1}", exc)


async def sample_rss(pids, peak: dict, stop: asyncio.Event, every=0.5):
    while True:
        for pid in pids:
            kb = rss_kb(pid)
            if kb is not None:
                peak[pid] = max(peak.get(pid, 0), kb)
        try:
            await asyncio.wait_for(stop.wait(), every)
            return
        except asyncio.TimeoutError:
            pass


# -- phases -------------------------------------------------------------------------------
async def idle_phase(url, args, pids, peak):
    """New visitors one at a time, then a few sessions with pauses: the idle figures."""
    run = Run()
    stop = asyncio.Event()
    sampler = asyncio.ensure_future(sample_rss(pids, peak, stop))
    for i in range(args.visits):
        try:
            run.visits.append(await page_time(url, TIMEOUT))
        except Exception as exc:  # noqa: BLE001
            run.fail(f"idle visitor {i + 1}", exc)
        await asyncio.sleep(1.0)
    hold = asyncio.Event()
    hold.set()                      # idle sessions close as soon as they are done
    rng = random.Random(1)
    stop_at = time.perf_counter() + args.idle_changes * args.think * 1.5 + 60
    await asyncio.gather(*[student(run, f"idle session {i + 1}", url, random.Random(100 + i),
                                   args.think, rng.uniform(0, args.think), stop_at, hold,
                                   changes=args.idle_changes)
                           for i in range(args.idle_sessions)])
    stop.set()
    await sampler
    return run


async def class_phase(url, args, pids, peak):
    run = Run()
    rng = random.Random(12)
    hold, stop = asyncio.Event(), asyncio.Event()
    t0 = time.perf_counter()
    stop_at = t0 + args.duration
    sampler = asyncio.ensure_future(sample_rss(pids, peak, stop))
    # the class opens its pages over the ramp; the heavy link is opened once they are in
    tasks = [asyncio.ensure_future(heavy(run, f"heavy session {i + 1}", url, args.heavy_query,
                                         random.Random(200 + i), args.think, args.ramp,
                                         stop_at, hold, args.heavy_hold))
             for i in range(args.heavy)]
    for i in range(args.sessions - args.heavy):
        is_map = i < args.maps
        kind = "map" if is_map else "ordinary"
        tasks.append(asyncio.ensure_future(student(
            run, f"{kind} session {i + 1}", url, random.Random(300 + i), args.think,
            rng.uniform(0, args.ramp), stop_at, hold, kind=kind, maps=is_map)))
    # new visitors spread over the loaded part (after the class has opened its pages)
    span = args.duration - args.ramp
    times = [args.ramp + span * (k + 1) / (args.visits + 1) for k in range(args.visits)]
    tasks.append(asyncio.ensure_future(visitors(run, url, times, t0)))
    # sessions finish their last action (bounded by its own timeout), then all are still open
    limit = stop_at + max(HEAVY_TIMEOUT, MAP_TIMEOUT) + 30
    while run.finished < args.sessions and time.perf_counter() < limit:
        await asyncio.sleep(0.2)
    if run.finished < args.sessions:
        run.errors.append(f"{args.sessions - run.finished} sessions still busy at the time limit")
    run.seconds = time.perf_counter() - t0
    stop.set()
    await sampler                                     # the last sample: every session open
    run.alive = {pid: alive(pid) for pid in pids}     # checked while the class is still open
    hold.set()
    await asyncio.wait(tasks, timeout=30)
    for t in tasks:
        t.cancel()
    return run


# -- report -------------------------------------------------------------------------------
def _ms(x: float) -> str:
    return "n/a" if x != x else f"{x * 1e3:.0f} ms"


def report(idle, load, *, alive_ok: dict, rss_peak_mb: dict, rss_idle_mb: dict,
           rss_limit_mb: float, log_lines: list, args) -> tuple[list[str], bool]:
    """The report's lines and whether every criterion passed (no I/O: tests call it).

    ``idle`` / ``load``: :class:`Run`-like objects (``lat``, ``visits``, ``errors``,
    ``map_times``, ``heavy_open``); ``alive_ok``: name -> bool; ``rss_*_mb``: name -> MB.
    """
    lines = []
    ok_all = True

    def crit(name, ok, text):
        nonlocal ok_all
        ok_all &= bool(ok)
        lines.append(f"{'PASS' if ok else 'FAIL'}  {name}: {text}")

    i50, i95 = pct(idle.lat["ordinary"], 0.5), pct(idle.lat["ordinary"], 0.95)
    o = load.lat["ordinary"]
    c50, c95 = pct(o, 0.5), pct(o, 0.95)
    ipage = statistics.median(idle.visits) if idle.visits else float("nan")
    worst = max(load.visits) if load.visits else float("nan")
    lines.append(f"idle: {len(idle.lat['ordinary'])} updates from {args.idle_sessions} sessions, "
                 f"p50 {_ms(i50)}, p95 {_ms(i95)}; new visitor's page median {_ms(ipage)} of "
                 f"{len(idle.visits)} ({', '.join(_ms(v) for v in idle.visits)})")
    lines.append(f"class: {args.sessions} sessions ({args.sessions - args.maps - args.heavy} "
                 f"ordinary, {args.maps} computing maps, {args.heavy} on the heaviest link "
                 f"?{args.heavy_query}{' held only' if args.heavy_hold else ''}), think "
                 f"{args.think:g} s, ramp {args.ramp:g} s, {args.duration:g} s")
    lines.append(f"  ordinary updates: {len(o)}, p50 {_ms(c50)}, p95 {_ms(c95)}, "
                 f"max {_ms(max(o) if o else float('nan'))}")
    m = load.lat["map"]
    lines.append(f"  map sessions' updates: {len(m)}, p50 {_ms(pct(m, 0.5))}, p95 "
                 f"{_ms(pct(m, 0.95))}; maps computed: {len(load.map_times)}, click -> maps "
                 f"p50 {_ms(pct(load.map_times, 0.5))}, max "
                 f"{_ms(max(load.map_times) if load.map_times else float('nan'))}")
    h = load.lat["heavy"]
    lines.append(f"  heavy link: page {', '.join(_ms(v) for v in load.heavy_open) or 'n/a'}; "
                 f"updates {len(h)}, p50 {_ms(pct(h, 0.5))}, max "
                 f"{_ms(max(h) if h else float('nan'))}")
    lines.append(f"  new visitors during the load: {', '.join(_ms(v) for v in load.visits) or 'none'}"
                 f"; the class's own {len(load.pages)} pages p50 {_ms(pct(load.pages, 0.5))}, "
                 f"max {_ms(max(load.pages) if load.pages else float('nan'))}")
    for name in rss_peak_mb:
        lines.append(f"  RSS {name}: idle peak {rss_idle_mb.get(name, float('nan')):.0f} MB, "
                     f"class peak {rss_peak_mb[name]:.0f} MB")
    errors = list(idle.errors) + list(load.errors)
    shown = (errors + log_lines)[:5]
    crit("errors", not errors and not log_lines,
         f"{len(errors)} in sessions/visitors, {len(log_lines)} in the server logs (limit 0)"
         + "".join(f"\n        {e}" for e in shown))
    dead = [n for n, ok in alive_ok.items() if not ok]
    crit("processes alive", alive_ok and not dead,
         f"{len(alive_ok) - len(dead)} of {len(alive_ok)} alive at the end"
         + (f" (dead: {', '.join(dead)})" if dead else ""))
    r95 = c95 / i95 if o and idle.lat["ordinary"] else float("nan")
    crit("ordinary p95", r95 <= LIMIT_P95,
         f"{_ms(c95)} under the class vs {_ms(i95)} idle = {r95:.2f}x (limit {LIMIT_P95:g}x; "
         f"p50 {_ms(c50)} vs {_ms(i50)} = {c50 / i50 if i50 == i50 and i50 else float('nan'):.2f}x)")
    rp = worst / ipage if load.visits and idle.visits else float("nan")
    crit("new visitor's page", rp <= LIMIT_PAGE,
         f"slowest of {len(load.visits)} under the class {_ms(worst)} vs idle median "
         f"{_ms(ipage)} = {rp:.2f}x (limit {LIMIT_PAGE:g}x)")
    over = {n: v for n, v in rss_peak_mb.items() if not v <= rss_limit_mb}
    crit("RSS per process", rss_peak_mb and not over,
         f"peak {', '.join(f'{n} {v:.0f} MB' for n, v in rss_peak_mb.items()) or 'n/a'} "
         f"(limit {rss_limit_mb:g} MB each)")
    lines.append(f"RESULT: {'PASS' if ok_all else 'FAIL'}")
    return lines, ok_all


# -- command line -------------------------------------------------------------------------
def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=_bounded(float, 10.0, 600.0), default=90.0,
                    help="seconds of class load, the ramp included (10-600)")
    ap.add_argument("--sessions", type=_bounded(int, 1, 200), default=30,
                    help="sessions of the class, maps and heavy ones included (1-200)")
    ap.add_argument("--maps", type=_bounded(int, 0, 200), default=5,
                    help="of them, sessions that also compute robustness maps")
    ap.add_argument("--heavy", type=_bounded(int, 0, 5), default=1,
                    help="of them, sessions on the heaviest link the bounds allow (0-5)")
    ap.add_argument("--heavy-query", default=None,
                    help="the heavy sessions' link query (default: the heaviest the bounds and "
                         "the step cap allow, found at the start)")
    ap.add_argument("--heavy-hold", action="store_true",
                    help="the heavy sessions only keep their page open (no changes)")
    ap.add_argument("--think", type=_bounded(float, 0.0, 60.0), default=THINK,
                    help="mean pause (s) before each action (uniform 0.5-1.5 x; 0-60)")
    ap.add_argument("--ramp", type=_bounded(float, 0.0, 120.0), default=10.0,
                    help="the class opens its pages over this many seconds (0-120)")
    ap.add_argument("--visits", type=_bounded(int, 1, 50), default=6,
                    help="new visitors timed idle, and again during the load (1-50)")
    ap.add_argument("--idle-sessions", type=_bounded(int, 1, 20), default=3)
    ap.add_argument("--idle-changes", type=_bounded(int, 1, 200), default=10)
    ap.add_argument("--rss-limit-mb", type=_bounded(float, 50.0, 65536.0), default=RSS_LIMIT_MB,
                    help=f"bound of every app process's peak RSS, MB (default {RSS_LIMIT_MB})")
    args = ap.parse_args(argv)
    if args.maps + args.heavy > args.sessions:
        ap.error(f"--maps {args.maps} + --heavy {args.heavy} exceed --sessions {args.sessions}")
    if args.ramp >= args.duration:
        ap.error(f"--ramp {args.ramp:g} must be shorter than --duration {args.duration:g}")
    if args.heavy_query is not None and not re.fullmatch(r"[A-Za-z0-9_.=&%+-]*",
                                                         args.heavy_query):
        ap.error("--heavy-query: only a plain query (key=value&...) without '?'")
    return args


class Terminated(KeyboardInterrupt):
    """SIGTERM: the same way out as Ctrl-C (the cluster is stopped), exit code 143."""


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def _sigterm(signum, frame):
    raise Terminated()


def main(argv=None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, _sigterm)
    if args.heavy and args.heavy_query is None:
        args.heavy_query, steps, cap = heaviest_query()
        print(f"heaviest link: ?{args.heavy_query} ({steps:,} steps per simulation; cap "
              f"{cap:,})", flush=True)
    env = {"TWOMASS_SESSION_LIFETIME_MS": "2000", "TWOMASS_CHECK_SESSIONS_MS": "1000"}
    t_all, load0 = time.perf_counter(), _loadavg()
    try:
        with cluster_state(env) as (url, pids, state_dir):
            nginx_pid = int(Path(state_dir, "nginx.pid").read_text().split()[0])
            names = {pid: f"app process {k + 1} (pid {pid})" for k, pid in enumerate(pids)}
            print(f"nginx + {len(pids)} processes at {url} (pids {pids}, nginx {nginx_pid})",
                  flush=True)
            # warm both processes (a new visitor lands on either), and see that pages work
            for k in range(6):
                try:
                    asyncio.run(page_time(url, TIMEOUT))
                except Exception as exc:  # noqa: BLE001 - no page, no benchmark: say why
                    print(f"FAIL  the app serves no working page (warm-up page {k + 1}): "
                          f"{type(exc).__name__}: {exc}"[:300], file=sys.stderr)
                    for line in log_errors(state_dir)[:5]:
                        print(f"        {line}", file=sys.stderr)
                    print("RESULT: FAIL", file=sys.stderr)
                    return 1
            time.sleep(3.0)
            idle_peak, load_peak = {}, {}
            idle = asyncio.run(idle_phase(url, args, pids, idle_peak))
            print(f"idle phase done ({len(idle.lat['ordinary'])} updates, "
                  f"{len(idle.visits)} pages)", flush=True)
            time.sleep(3.0)      # the idle sessions are dropped
            load = asyncio.run(class_phase(url, args, pids, load_peak))
            alive_ok = {names[p]: ok for p, ok in load.alive.items()}
            alive_ok[f"nginx (pid {nginx_pid})"] = alive(nginx_pid)
            log_lines = log_errors(state_dir)
            lines, ok = report(
                idle, load, alive_ok=alive_ok,
                rss_peak_mb={names[p]: kb / 1024 for p, kb in load_peak.items()},
                rss_idle_mb={names[p]: kb / 1024 for p, kb in idle_peak.items()},
                rss_limit_mb=args.rss_limit_mb, log_lines=log_lines, args=args)
    except KeyboardInterrupt as exc:
        print("interrupted: every process started was stopped", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    print("\n".join(lines))
    print(f"(total {time.perf_counter() - t_all:.0f} s; this client used {time.process_time():.0f} s "
          f"of CPU; load average at the start {load0}, at the end {_loadavg()}: other jobs on "
          f"the machine count in it)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
