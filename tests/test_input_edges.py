"""Input edges of the core (issue 12): result arrays own their samples, the public work estimate
simulation_steps, the bound of simulate_batch and the one ASCII number parser."""
from __future__ import annotations

import dataclasses
import doctest
import gc
import importlib
import math
import time
import tracemalloc

import numpy as np
import pytest

import twomass
from twomass import Scenario, SimResult, simulate, simulate_batch

sim = importlib.import_module("twomass.simulate")   # `twomass.simulate` is the function
robustness = importlib.import_module("twomass.robustness")
validate = importlib.import_module("twomass._validate")

CHANNELS = ("t", "omega_ref", "omega_M", "omega_L", "T_M", "T_s", "T_L", "d_hat", "theta")

# 200 001 samples would be 1.6 MB per channel, the fine record 8 x 3.2 MB
FINE = Scenario(K_s=3.2e5, t_end=50.0)


def _arrays(result):
    return {f.name: getattr(result, f.name) for f in dataclasses.fields(SimResult)
            if isinstance(getattr(result, f.name), np.ndarray)}


# ---------------------------------------------------------------- 1. SimResult owns its arrays
@pytest.mark.parametrize("scenario, n_points", [
    (Scenario(), 2001),                  # one internal step per output interval
    (Scenario(), 11),                    # 36 internal steps per output interval
    (Scenario(sample_time=0.01), 501),
    (FINE, 101),
], ids=["default", "coarse", "sampled", "fine-record"])
def test_result_arrays_own_their_samples(scenario, n_points):
    r = simulate(scenario, n_points=n_points)
    arrays = _arrays(r)
    assert set(arrays) == set(CHANNELS)
    for name, a in arrays.items():
        assert a.shape == (n_points,), name
        assert a.flags.owndata and a.base is None, f"{name} is a view into a larger array"
        assert a.nbytes == n_points * a.itemsize, name
    # no two fields share memory: writing one leaves the others alone
    for name, a in arrays.items():
        for other, b in arrays.items():
            assert other == name or not np.shares_memory(a, b), (name, other)


def test_result_does_not_keep_the_fine_record_alive():
    n_fine = sim.simulation_steps(FINE, 11)
    assert n_fine >= 100_000                      # the record: 8 channels x 8 bytes x n_fine
    simulate(FINE, n_points=11)                   # compile / fill the caches first
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        r = simulate(FINE, n_points=11)
        gc.collect()
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    assert r.t.size == 11
    assert held < 8 * 8 * n_fine / 20, f"{held} bytes still held after simulate"


def test_result_values_are_the_fine_record_subsampled():
    """The coarse output is every k-th sample of the same run on its own internal grid."""
    s = Scenario()
    n = sim.simulation_steps(s, 11)
    assert n > 10 and n % 10 == 0
    assert sim.simulation_steps(s, n + 1) == n          # one internal step per output interval
    coarse, fine = simulate(s, n_points=11), simulate(s, n_points=n + 1)
    every = n // 10
    for name in CHANNELS:
        np.testing.assert_array_equal(getattr(coarse, name), getattr(fine, name)[::every],
                                      err_msg=name)
    assert coarse.metrics == fine.metrics


@pytest.mark.parametrize("n_points", [11, 2001])
def test_result_time_grid(n_points):
    s = Scenario()
    r = simulate(s, n_points=n_points)
    assert r.t[0] == 0.0 and r.t[-1] == s.t_end
    np.testing.assert_allclose(r.t, np.linspace(0.0, s.t_end, n_points), rtol=0, atol=1e-12)
    n = sim.simulation_steps(s, n_points)
    np.testing.assert_array_equal(r.t, np.linspace(0.0, s.t_end, n + 1)[::n // (n_points - 1)])


# ---------------------------------------------------------------- 2. simulation_steps
@pytest.mark.parametrize("scenario", [Scenario(), Scenario(K_s=400.0, J_total=2.0),
                                      FINE, Scenario(t_end=0.1, disturbance_time=0.0)],
                         ids=["default", "stiff", "fine", "short"])
@pytest.mark.parametrize("n_points", [11, 1001, 2001, 100_001])
def test_simulation_steps_is_the_documented_count(scenario, n_points):
    # the output spacing subdivided to 1/4 rad of the real plant's resonance
    spacing = scenario.t_end / (n_points - 1)
    per_interval = max(1, math.ceil(spacing * scenario.real_plant().omega_r / 0.25))
    n = sim.simulation_steps(scenario, n_points)
    assert type(n) is int
    assert n == (n_points - 1) * per_interval
    if n_points == 2001:
        assert sim.simulation_steps(scenario) == n            # the default is simulate()'s


def test_simulation_steps_does_not_raise_above_max_steps():
    s = Scenario(K_s=1e6, t_end=1000.0, disturbance_time=1.0)
    n = sim.simulation_steps(s, 11)
    assert n > sim.MAX_STEPS
    with pytest.raises(ValueError) as info:                   # simulate refuses the same count
        simulate(s, n_points=11)
    assert f"{n} steps > {sim.MAX_STEPS}" in str(info.value)


def test_check_steps_is_the_count_simulate_runs_or_its_refusal():
    s = Scenario(K_s=100.0)
    assert sim.check_steps(s, 11) == sim.simulation_steps(s, 11) == 3550     # the doctest case
    at_limit = Scenario(t_end=1000.0, K_s=79710.0, disturbance_time=1.0)
    assert sim.check_steps(at_limit) == sim.MAX_STEPS
    over = Scenario(K_s=1e6, t_end=1000.0, disturbance_time=1.0)
    with pytest.raises(ValueError) as checked:
        sim.check_steps(over, 11)
    with pytest.raises(ValueError) as run:
        simulate(over, n_points=11)
    assert str(checked.value) == str(run.value)
    with pytest.raises(ValueError, match="n_points"):
        sim.check_steps(s, 10)


@pytest.mark.parametrize("n, ok", [(11, True), (100_001, True), (np.int64(2001), True),
                                   (10, False), (100_002, False), (2001.0, False), (True, False)])
def test_check_n_points_is_the_simulation_grid_bound(n, ok):
    assert sim.N_POINTS_RANGE == (11, 100_001)
    if ok:
        assert sim.check_n_points(n) == n and type(sim.check_n_points(n)) is int
    else:
        with pytest.raises(ValueError, match=r"n_points must be an integer in \[11, 100001\]"):
            sim.check_n_points(n)


def test_simulation_steps_of_the_issue_case():
    """t_end = 1000 s with K_s = 79710: the 2 M step run of the issue, exactly at the limit."""
    s = Scenario(t_end=1000.0, K_s=79710.0, disturbance_time=1.0)
    assert sim.simulation_steps(s) == sim.MAX_STEPS == 2_000_000


@pytest.mark.parametrize("bad, word", [({"observer": "fast"}, "Scenario"), (None, "Scenario")])
def test_simulation_steps_rejects_non_scenario(bad, word):
    with pytest.raises(ValueError, match=word):
        sim.simulation_steps(bad)


@pytest.mark.parametrize("n", [10, 100_002, 2.5, True, "100"])
def test_simulation_steps_rejects_bad_n_points(n):
    with pytest.raises(ValueError, match="n_points"):
        sim.simulation_steps(Scenario(), n)


def test_simulation_steps_exported():
    assert "simulation_steps" in twomass.__all__ and "simulation_steps" in sim.__all__
    assert twomass.simulation_steps is sim.simulation_steps


def _doctests(module, name=None):
    tests = doctest.DocTestFinder().find(module)
    return [t for t in tests if t.examples and (name is None or t.name.endswith("." + name))]


@pytest.mark.parametrize("module, name", [(sim, "simulation_steps"),
                                          (validate, "parse_number")])
def test_doctests_run(module, name):
    assert _doctests(module, name), f"{module.__name__}.{name} has no Examples"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in _doctests(module):
        runner.run(test)
    assert runner.failures == 0 and runner.tries > 0


# ---------------------------------------------------------------- 3. simulate_batch is bounded
def test_batch_run_limit_is_the_map_limit():
    assert sim.MAX_BATCH_RUNS == robustness.MAX_RUNS == 40_000


@pytest.mark.parametrize("as_generator", [False, True], ids=["list", "generator"])
def test_simulate_batch_refuses_too_many_scenarios(as_generator):
    n = sim.MAX_BATCH_RUNS + 1
    scenarios = [Scenario()] * n
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        simulate_batch(iter(scenarios) if as_generator else scenarios)
    assert time.perf_counter() - t0 < 5.0                     # refused before running anything
    msg = str(info.value)
    assert "scenarios" in msg and str(sim.MAX_BATCH_RUNS) in msg
    if not as_generator:
        assert str(n) in msg


def test_simulate_batch_refuses_too_many_steps():
    long = Scenario(t_end=1000.0, K_s=79710.0, disturbance_time=1.0)     # MAX_STEPS each
    n = sim.MAX_BATCH_STEPS // sim.simulation_steps(long) + 1
    assert n <= sim.MAX_BATCH_RUNS
    t0 = time.perf_counter()
    with pytest.raises(ValueError) as info:
        simulate_batch([long] * n)
    assert time.perf_counter() - t0 < 5.0
    msg = str(info.value)
    assert f"{n * sim.simulation_steps(long)}" in msg and str(sim.MAX_BATCH_STEPS) in msg


def test_simulate_batch_step_budget_is_inclusive(monkeypatch):
    s = Scenario(t_end=2.0, disturbance_time=1.0)
    steps = sim.simulation_steps(s)
    monkeypatch.setattr(sim, "MAX_BATCH_STEPS", 3 * steps)
    assert simulate_batch([s] * 3)["stable"].shape == (3,)
    with pytest.raises(ValueError, match=str(4 * steps)):
        simulate_batch([s] * 4)


# ---------------------------------------------------------------- 9. parse_number
@pytest.mark.parametrize("text, value", [
    ("12", 12.0), ("-1.5e-3", -1.5e-3), ("+3", 3.0), (".5", 0.5), ("5.", 5.0), ("1E3", 1000.0),
    ("0", 0.0), ("-0.0", 0.0), ("  2.5\t", 2.5), ("1e-400", 0.0), ("007", 7.0),
])
def test_parse_number_ascii_forms(text, value):
    got = validate.parse_number(text, "K_s")
    assert type(got) is float and got == value


@pytest.mark.parametrize("text, value", [("inf", math.inf), ("-inf", -math.inf),
                                         ("+Infinity", math.inf), ("INF", math.inf)])
def test_parse_number_inf_only_where_allowed(text, value):
    assert validate.parse_number(text, "torque_limit", allow_inf=True) == value
    with pytest.raises(ValueError, match="^K_s must be finite"):
        validate.parse_number(text, "K_s")


EXOTIC = {
    "arabic-indic": "\u0661\u0662",                 # "١٢": float() gives 12.0
    "extended-arabic": "\u06f1\u06f2",
    "devanagari": "\u0967\u0968",
    "fullwidth": "\uff11\uff12",
    "mixed": "1\u0662",
    "underscore": "1_000",
    "underscore-fraction": "2.5_0",
    "leading-underscore-zero": "0_2",
    "nbsp": "\u00a012",
    "em-space": "12\u2003",
}


@pytest.mark.parametrize("text", list(EXOTIC.values()), ids=list(EXOTIC))
def test_python_float_takes_the_exotic_forms(text):
    """Why parse_number exists: float() and int() take all of these silently."""
    assert math.isfinite(float(text))


@pytest.mark.parametrize("text", list(EXOTIC.values()), ids=list(EXOTIC))
def test_parse_number_refuses_exotic_forms(text):
    with pytest.raises(ValueError) as info:
        validate.parse_number(text, "gamma1")
    msg = str(info.value)
    assert msg.startswith("gamma1 must be") and "ASCII" in msg and repr(text) in msg


OTHER_TEXT = ["", "   ", "abc", "nan", "NaN", "-nan", "1e", "e3", "--1", "0x10", "1,5", "1\u20092",
              "\u00bd", "\u00b2", "1 2", "1e400", "-1e400", "9" * 400, "inf"]


@pytest.mark.parametrize("text", OTHER_TEXT, ids=[ascii(t)[:20] for t in OTHER_TEXT])
def test_parse_number_refuses_other_text(text):
    with pytest.raises(ValueError) as info:
        validate.parse_number(text, "J_total")
    assert str(info.value).startswith("J_total must be")


def test_parse_number_overflow_message():
    with pytest.raises(ValueError, match=r"^K_s must be finite"):
        validate.parse_number("1" + "0" * 400, "K_s")


@pytest.mark.parametrize("bad", [12, 1.5, b"12", None, ["1"]])
def test_parse_number_needs_text(bad):
    with pytest.raises(ValueError, match="^t_end must be"):
        validate.parse_number(bad, "t_end")


def test_parse_number_message_is_short():
    with pytest.raises(ValueError) as info:
        validate.parse_number("x" * 100_000, "t_end")
    assert len(str(info.value)) < 300


@pytest.mark.parametrize("text, value", [("101", 101), ("+7", 7), ("  11 ", 11), ("0", 0)])
def test_parse_integer_ascii_forms(text, value):
    got = validate.parse_integer(text, "n_points")
    assert type(got) is int and got == value


@pytest.mark.parametrize("text", ["1_01", "\u0661\u0660\u0661", "\uff11\uff10\uff11", "1.0",
                                  "1e3", "", "ten", "9" * 5000, "\u00a0101"],
                         ids=["underscore", "arabic-indic", "fullwidth", "point", "exponent",
                              "empty", "word", "5000-digits", "nbsp"])
def test_parse_integer_refuses(text):
    with pytest.raises(ValueError) as info:
        validate.parse_integer(text, "n_points")
    assert str(info.value).startswith("n_points must be") and len(str(info.value)) < 300
