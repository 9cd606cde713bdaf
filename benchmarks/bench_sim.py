"""Simulation speed and accuracy: twomass engine vs python-control and solve_ivp.

Run:  python benchmarks/bench_sim.py [--repeat N] [--batch N]

Prints, from one run on this machine (medians; ratios against the baselines
measured in the same run):
- per-simulation time and max |ω_M, ω_L| error (against DOP853 rtol 1e-13,
  split at the load step) of: twomass.simulate; python-control nlsys +
  input_output_response at rtol 1e-8 with the load step as a breakpoint (two
  pieces); solve_ivp LSODA rtol 1e-8 with a plain Python right-hand side;
- batch throughput of twomass.simulate_batch (simulations per second);
- numba first-call time in a fresh process, cold (empty cache) and warm.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import twomass as tm
from reference_model import make_rhs, reference


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run_control(scenario, t):
    import control as ct

    rhs, _ = make_rhs(scenario)
    sys_ = ct.nlsys(lambda t_, x, u, params: rhs(t_, x, u[0]),
                    lambda t_, x, u, params: x[:2], states=5, inputs=1, outputs=2)
    t_d = scenario.disturbance_time
    x0 = np.zeros(5)
    outs = []
    for t0, t1, T_L in ((0.0, t_d, 0.0), (t_d, scenario.t_end, scenario.disturbance_step)):
        mask = (t >= t0) & (t <= t1) if t0 == 0.0 else (t > t0) & (t <= t1)
        T = np.concatenate(([t0], t[mask], [t1])) if True else None
        T = np.unique(T)
        resp = ct.input_output_response(sys_, T, np.full(T.size, T_L), x0,
                                        solve_ivp_kwargs=dict(rtol=1e-8, atol=1e-10))
        keep = np.isin(T, t[mask])
        outs.append(resp.outputs[:, keep])
        x0 = resp.states[:, -1]
    return np.concatenate(outs, axis=1)


def run_lsoda(scenario, t):
    return reference(scenario, t, method="LSODA", rtol=1e-8, atol=1e-10)


def err(a, b):
    return float(np.max(np.abs(a - b)))


def first_call_time(cache_dir):
    code = ("import time; t=time.perf_counter(); import twomass as tm; "
            "tm.simulate(tm.Scenario()); print(time.perf_counter()-t)")
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--batch", type=int, default=5000)
    args = ap.parse_args()

    print("# per simulation: default 50 s scenario (paper conditions), medians")
    print(f"{'case':<12}{'method':<30}{'time ms':>10}{'max err':>11}{'speed-up':>10}")
    for obs, R0 in (("fast", 1.0), ("slow", 1.0), ("fast", 0.2), ("slow", 5.0)):
        sc = tm.Scenario(observer=obs, inertia_ratio=R0)
        tm.simulate(sc)
        t_eng, res = median_time(lambda: tm.simulate(sc), max(20, 10 * args.repeat))
        t = res.t
        ref = reference(sc, t)
        t_ct, y_ct = median_time(lambda: run_control(sc, t), args.repeat)
        t_ls, y_ls = median_time(lambda: run_lsoda(sc, t), args.repeat)
        rows = [("twomass.simulate", t_eng, err(np.vstack([res.omega_M, res.omega_L]), ref)),
                ("python-control nlsys 1e-8", t_ct, err(y_ct, ref)),
                ("solve_ivp LSODA 1e-8", t_ls, err(y_ls, ref))]
        for name, tt, e in rows:
            print(f"{obs + ' R0=' + str(R0):<12}{name:<30}{tt * 1e3:>10.3f}{e:>11.2e}"
                  f"{tt / t_eng:>9.0f}x")
        print(f"{'':<12}ratio python-control / twomass = {t_ct / t_eng:.0f}x "
              f"(target >= 200x), LSODA / twomass = {t_ls / t_eng:.0f}x")

    print("\n# batch: simulate_batch over a robustness grid (fast and slow, R0 x err_JL)")
    n_side = int(np.sqrt(args.batch / 2))
    scs = [tm.Scenario(observer=o, inertia_ratio=float(r), err_JL=float(e))
           for o in ("fast", "slow") for r in np.geomspace(0.05, 20, n_side)
           for e in np.linspace(-0.5, 0.5, n_side)]
    tm.simulate_batch(scs[:4])
    t_b, _ = median_time(lambda: tm.simulate_batch(scs), 3)
    t_1, _ = median_time(lambda: [tm.simulate(s) for s in scs[:200]], 3)
    print(f"{len(scs)} simulations: {t_b:.2f} s -> {len(scs) / t_b:.0f} simulations/s "
          f"(target >= 5000/s on 2 cores); one-by-one simulate(): {200 / t_1:.0f}/s, "
          f"batch speed-up {200 / t_1 and (len(scs) / t_b) / (200 / t_1):.1f}x")

    print("\n# numba first call in a fresh process (import + first simulate)")
    with tempfile.TemporaryDirectory() as d:
        cold = first_call_time(d)
        warm = statistics.median(first_call_time(d) for _ in range(3))
    print(f"cold (empty cache): {cold:.2f} s   warm (cache=True): {warm:.2f} s   "
          f"ratio {cold / warm:.0f}x")


if __name__ == "__main__":
    main()
