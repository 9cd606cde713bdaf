"""Robustness map speed: twomass.robustness_map vs simulate() in a loop and simulate_batch.

Run:  python benchmarks/bench_robustness.py [--repeat N] [--n N] [--subset N]

Prints, from one run on this machine (medians of --repeat runs after a warm-up;
ratios against baselines measured in the same run):
- robustness_map(Scenario()) for both observers at n x n (default 50 x 50 =
  5000 simulations of the default 50 s scenario), target <= 1 s on 2 cores;
- its split into building the kernel parameter rows and running the kernel
  (8 chunks for progress, dynamic scheduling; and one unchunked call with
  numba's default static scheduling, as simulate_batch runs it);
- baseline 1: the same scenarios through a plain Python loop of simulate(),
  timed on an evenly spread subset (--subset, default 200) and extrapolated;
- baseline 2: the same scenarios built one by one as Scenario objects and run
  through simulate_batch (parameter rows by simulate_batch's own loop).
The 1-minute load average is printed too: the machine may be shared.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import twomass as tm
from twomass import _kernel as K
from twomass import robustness as rob


def median_time(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--n", type=int, default=50, help="grid points per axis")
    ap.add_argument("--subset", type=int, default=200, help="simulate() calls timed")
    args = ap.parse_args()
    repeat = max(5, args.repeat)
    n = args.n
    observers = ("fast", "slow")
    base = tm.Scenario()
    total = n * n * len(observers)

    t_warm = tm.warmup()
    rob.robustness_map(base, n_ratio=4, n_error=3)
    print(f"# warm-up (numba cache load): {t_warm:.2f} s; load average (1 min) "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")

    print(f"\n# robustness_map(Scenario()), {len(observers)} observers x {n} x {n} = "
          f"{total} simulations of {base.t_end:g} s; medians of {repeat} rounds, the cases "
          "interleaved in each round")
    m = rob.robustness_map(base, n_ratio=n, n_error=n)
    ratios, errors = m.inertia_ratio, m.error
    P, valid, _ = rob._parameter_rows(base, observers, "err_JL", ratios, errors, rob.MAP_N_POINTS)
    rows = np.ascontiguousarray(P.reshape(-1, K.N_PARAMS))
    out = np.empty((rows.shape[0], K.N_METRICS))

    def scenarios():
        return [base.replace(observer=o, inertia_ratio=float(r), err_JL=float(e))
                for e in errors for r in ratios for o in observers]

    cases = {
        "map": lambda: rob.robustness_map(base, n_ratio=n, n_error=n),
        "build": lambda: rob._parameter_rows(base, observers, "err_JL", ratios, errors, rob.MAP_N_POINTS),
        "kernel": lambda: rob._run(P, valid, None),
        "kernel1": lambda: K.batch_metrics(rows, out),
        "scen": scenarios,
        "batch": lambda: tm.simulate_batch(scenarios()),
    }
    times = {k: [] for k in cases}
    for _ in range(repeat):
        for k, fn in cases.items():
            times[k].append(median_time(fn, 1)[0])
    t = {k: statistics.median(v) for k, v in times.items()}
    t_map, t_build, t_kern = t["map"], t["build"], t["kernel"]
    print(f"{'robustness_map total':<46}{t_map:>8.3f} s  ({total / t_map:,.0f} sims/s; "
          f"target <= 1 s: {'met' if t_map <= 1.0 else 'NOT met'}; "
          f"min {min(times['map']):.3f} s)")
    print(f"{'  build parameter rows':<46}{t_build:>8.3f} s  ({t_build / (t_build + t_kern):.0%} "
          f"of build + kernel, {t_build / total * 1e6:.1f} us/simulation)")
    print(f"{'  kernel, 8 chunks, dynamic scheduling':<46}{t_kern:>8.3f} s  "
          f"({t_kern / (t_build + t_kern):.0%})")
    print(f"{'  kernel, one call, static (as simulate_batch)':<46}{t['kernel1']:>8.3f} s  "
          f"(ratio chunked / one call = {t_kern / t['kernel1']:.2f})")

    scs = scenarios()
    step = max(1, total // args.subset)
    subset = scs[::step][:args.subset]
    for s in subset[:3]:
        tm.simulate(s, n_points=rob.MAP_N_POINTS)
    t_sub, _ = median_time(lambda: [tm.simulate(s, n_points=rob.MAP_N_POINTS) for s in subset],
                           max(3, repeat // 2))
    t_loop = t_sub / len(subset) * total

    print(f"\n# baselines, the same {total} scenarios")
    print(f"{'Scenario objects + simulate_batch (2001 pts)':<46}{t['batch']:>8.3f} s  "
          f"(of which {t['scen']:.3f} s building the Scenario list)  "
          f"ratio / robustness_map = {t['batch'] / t_map:.2f}x")
    print(f"{'loop of simulate(n_points=1001), extrapolated':<46}{t_loop:>8.3f} s  "
          f"({len(subset)} timed, every {step}th cell, {t_sub / len(subset) * 1e3:.3f} ms each)  "
          f"ratio / robustness_map = {t_loop / t_map:.1f}x")
    print(f"\nload average (1 min) at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
