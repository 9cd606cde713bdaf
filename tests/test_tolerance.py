"""twomass.sweep and twomass.monte_carlo: locally, on a real Dask LocalCluster, and bad input.

Expected values: each cell and sample re-run on its own with twomass.simulate (the grid and
the samples must map to the right scenarios), the Wilson interval's closed form at known
points, and, on the cluster, the local run's arrays compared element for element.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

import twomass as tm
from twomass import tolerance
from twomass.simulate import METRIC_NAMES

BASE = tm.Scenario(t_end=30.0, disturbance_time=15.0)
SPREAD = {"err_JL": ("uniform", -0.3, 0.3), "K_s": ("normal", 1.0, 0.05),
          "backlash": ("uniform", 0.0, 0.03)}
SPEC = {"overshoot": 0.5, "settling_time": 12.0, "stable": True}


def _same(a, b):
    """Equal arrays, NaN where the other is NaN."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def test_sweep_cells_are_the_scenarios_of_their_coordinates():
    ds = tm.tolerance.sweep(BASE, {"inertia_ratio": [0.5, 2.0], "err_Ks": [-0.2, 0.0, 0.2],
                                   "backlash": [0.0, 0.02]})
    assert dict(ds.sizes) == {"inertia_ratio": 2, "err_Ks": 3, "backlash": 2, "observer": 2}
    assert list(ds.observer.values) == ["fast", "slow"]
    assert tm.Scenario.from_dict(json.loads(ds.attrs["base"])) == BASE
    for r in (0.5, 2.0):
        for e in (-0.2, 0.2):
            for o in ("fast", "slow"):
                m = tm.simulate(BASE.replace(inertia_ratio=r, err_Ks=e, backlash=0.02,
                                             observer=o)).metrics
                cell = ds.sel(inertia_ratio=r, err_Ks=e, backlash=0.02, observer=o)
                for name in METRIC_NAMES:
                    assert float(cell[name]) == float(m[name]), (r, e, o, name)
    assert bool(ds.valid.all())


def test_sweep_marks_combinations_that_are_not_scenarios(tmp_path):
    ds = tm.tolerance.sweep(BASE.replace(t_end=20.0, disturbance_time=10.0),
                            {"t_end": [5.0, 20.0]}, observers=("fast",))
    # t_end = 5 puts the load step (t = 10) after the end: not a Scenario
    assert ds.valid.values.tolist() == [False, True]
    assert math.isnan(float(ds.overshoot.sel(t_end=5.0, observer="fast")))
    path = tmp_path / "sweep.nc"
    ds.to_netcdf(path)                                       # saves as it is
    import xarray as xr
    back = xr.load_dataset(path)
    assert _same(back.overshoot.values, ds.overshoot.values)
    assert json.loads(back.attrs["base"]) == json.loads(ds.attrs["base"])


def test_monte_carlo_counts_what_each_sample_does():
    res = tm.tolerance.monte_carlo(BASE, SPREAD, 60, spec=SPEC, seed=3)
    for o in res.observers:
        met = 0
        for i in range(res.n):
            s = res.scenario(BASE, i, o)
            m = tm.simulate(s).metrics
            ok = m["stable"] and m["overshoot"] <= 0.5 and m["settling_time"] <= 12.0
            met += ok
            assert float(res.metrics[o]["overshoot"][i]) == pytest.approx(m["overshoot"],
                                                                          rel=1e-6)
        assert res.met[o] == met
        assert res.probability[o] == met / 60
        assert res.interval[o] == tm.tolerance.wilson_interval(met, 60)
        for f in res.failed[o]:
            m = tm.simulate(res.scenario(BASE, f["sample"], o)).metrics
            assert not (m["stable"] and m["overshoot"] <= 0.5 and m["settling_time"] <= 12.0)
    # the samples lie in the spread, clipped to the bounds
    assert res.samples["err_JL"].min() >= -0.3 and res.samples["err_JL"].max() <= 0.3
    assert res.samples["backlash"].min() >= 0.0


@pytest.mark.parametrize("k, n, lo, hi", [
    (0, 10, 0.0, 0.27753),       # z²/(n + z²) = 3.8415/13.8415
    (10, 10, 0.72247, 1.0),
    (5, 10, 0.23659, 0.76341),   # (0.5 + 0.19207 ± 0.30546·...)/1.38415, by hand
])
def test_wilson_interval_closed_form(k, n, lo, hi):
    a, b = tm.tolerance.wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-5) and b == pytest.approx(hi, abs=1e-5)


def test_samples_are_seeded_per_batch_not_per_run():
    """Batch k draws from default_rng([seed, k]): the first 1,000 samples of a 1,500-sample
    run are the 1,000 of a 1,000-sample run, and a different seed draws others."""
    a = tm.tolerance.monte_carlo(BASE, {"err_JL": ("uniform", -0.2, 0.2)}, 1500,
                                 spec={"stable": True}, observers=("fast",))
    b = tm.tolerance.monte_carlo(BASE, {"err_JL": ("uniform", -0.2, 0.2)}, 1000,
                                 spec={"stable": True}, observers=("fast",))
    assert np.array_equal(a.samples["err_JL"][:1000], b.samples["err_JL"])
    rng = np.random.default_rng([0, 1])
    assert np.array_equal(a.samples["err_JL"][1000:], rng.uniform(-0.2, 0.2, 500))


@pytest.mark.parametrize("call, text", [
    (lambda: tolerance.sweep(BASE, {"observer": [1]}), "not a numeric Scenario field"),
    (lambda: tolerance.sweep(BASE, {"no_such": [1]}), "not a numeric Scenario field"),
    (lambda: tolerance.sweep(BASE, {"err_JL": [0.9]}), "in [-0.5, 0.5]"),
    (lambda: tolerance.sweep(BASE, {"err_JL": []}), "1 or more finite values"),
    (lambda: tolerance.sweep(BASE, {"err_JL": ["a"]}), "must be numbers"),
    (lambda: tolerance.sweep(BASE, {"err_JL": np.zeros(4000), "err_JM": np.zeros(4000)}),
     "MAX_SWEEP_RUNS"),
    (lambda: tolerance.sweep(BASE, {"err_JL": [0]}, observers=("fast", "fast")), "observers"),
    (lambda: tolerance.monte_carlo(BASE, {"err_JL": ("uniform", -1, 1)}, 10, spec=SPEC),
     "a uniform range must lie in err_JL's bounds"),
    (lambda: tolerance.monte_carlo(BASE, {"K_s": ("normal", 1, 0)}, 10, spec=SPEC),
     "sd be > 0"),
    (lambda: tolerance.monte_carlo(BASE, {"K_s": ("lognormal", 1, 2)}, 10, spec=SPEC),
     "('uniform', low, high)"),
    (lambda: tolerance.monte_carlo(BASE, SPREAD, tolerance.MAX_SAMPLES + 1, spec=SPEC),
     "n must be an integer in [1, 2,000,000]"),
    (lambda: tolerance.monte_carlo(BASE, SPREAD, 10, spec={"speed": 1}), "not a metric"),
    (lambda: tolerance.monte_carlo(BASE, SPREAD, 10, spec={"overshoot": math.nan}),
     "finite number"),
    (lambda: tolerance.monte_carlo(BASE, SPREAD, 10, spec={"stable": "yes"}), "True or False"),
    (lambda: tolerance.monte_carlo(BASE, SPREAD, 10, spec=SPEC, seed=-1), "seed"),
])
def test_bad_input_is_refused_naming_what(call, text):
    with pytest.raises(ValueError) as info:
        call()
    assert text in str(info.value)


def test_an_unreachable_scheduler_is_a_clear_error(monkeypatch):
    monkeypatch.setenv(tolerance.SCHEDULER_ENV, "tcp://127.0.0.1:9")
    monkeypatch.setattr(tolerance, "CONNECT_TIMEOUT", "2s")
    with pytest.raises(ValueError, match="cannot be reached"):
        tolerance.monte_carlo(BASE, SPREAD, 10, spec=SPEC)


def test_cli_monte_carlo_writes_the_result(tmp_path):
    spec = {"base": {"t_end": 30.0, "disturbance_time": 15.0}, "n": 40, "seed": 1,
            "spread": {"err_JL": ["uniform", -0.3, 0.3]}, "spec": {"stable": True},
            "observers": ["fast", "slow"]}
    path = tmp_path / "mc.json"
    path.write_text(json.dumps(spec))
    out = tmp_path / "out.json"
    r = subprocess.run([sys.executable, "-m", "twomass.cli", "monte-carlo", str(path), "--out",
                        str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(out.read_text())
    res = tolerance.monte_carlo(BASE.replace(), {"err_JL": ("uniform", -0.3, 0.3)}, 40,
                                spec={"stable": True}, seed=1)
    assert got["observers"]["fast"]["met"] == res.met["fast"]
    assert "P(spec met)" in r.stdout


@pytest.mark.parametrize("spec, text", [
    ({"axes": {"err_JL": [0.0]}, "colour": 1}, "unknown key(s) ['colour']"),
    ({"axes": {"err_JL": {"start": 0, "stop": 1}}}, "a range is"),
    ({}, "needs ['axes']"),
])
def test_cli_sweep_errors_are_one_line(tmp_path, spec, text):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(spec))
    r = subprocess.run([sys.executable, "-m", "twomass.cli", "sweep", str(path), "--out",
                        str(tmp_path / "o.nc")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr


# -- on a real cluster ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import Client, LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                     silence_logs=40)
    client = Client(c)
    client.run(tm.warmup)                    # each worker loads the kernels from the cache
    yield client
    client.close()
    c.close()


def test_a_cluster_gives_the_local_results_cell_for_cell(cluster):
    axes = {"inertia_ratio": np.geomspace(0.2, 5, 9), "err_JL": np.linspace(-0.3, 0.3, 250)}
    local = tolerance.sweep(BASE, axes)
    remote = tolerance.sweep(BASE, axes, client=cluster)          # 3 tasks of 1,000 cells
    for name in METRIC_NAMES:
        assert _same(local[name].values, remote[name].values), name


def test_a_cluster_gives_the_local_samples_sample_for_sample(cluster):
    local = tolerance.monte_carlo(BASE, SPREAD, 2500, spec=SPEC, seed=7)
    remote = tolerance.monte_carlo(BASE, SPREAD, 2500, spec=SPEC, seed=7, client=cluster)
    assert remote.met == local.met and remote.interval == local.interval
    for o in local.observers:
        for name in METRIC_NAMES:
            assert _same(local.metrics[o][name], remote.metrics[o][name]), (o, name)


def test_a_worker_killed_during_a_run_and_the_results_are_the_same(cluster):
    local = tolerance.monte_carlo(BASE, SPREAD, 6000, spec=SPEC, seed=11)
    pids = list(cluster.run(os.getpid).values())
    killed = threading.Event()

    def progress(fraction):
        if fraction < 1 and not killed.is_set():         # after the first batch came back
            killed.set()
            os.kill(pids[0], signal.SIGKILL)

    remote = tolerance.monte_carlo(BASE, SPREAD, 6000, spec=SPEC, seed=11, client=cluster,
                                   progress=progress)
    assert killed.is_set()
    assert remote.met == local.met
    for o in local.observers:
        assert _same(local.metrics[o]["iae"], remote.metrics[o]["iae"])
