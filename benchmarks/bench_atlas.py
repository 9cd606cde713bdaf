"""Monte Carlo throughput: this machine's numba threads vs a 2-worker Dask LocalCluster (issue 17).

Run:  python benchmarks/bench_atlas.py [--samples 1000000] [--curve 20000]

Baseline, measured in the same run: ``twomass.monte_carlo`` without a client (one process,
numba threads on every core). Against it: the same call with a ``LocalCluster`` of 2 worker
processes × 1 thread on the same cores (``NUMBA_NUM_THREADS=1`` in each worker: the cores are
not shared twice). Printed: samples/s of both and their ratio (the issue's aim: the cluster at
≥ 0.8× local, i.e. ≤ 20 % overhead); the batch-size curve (cluster samples/s per batch size);
and the measured cost of one batch on one core and the cluster's overhead per task, from which
a run on N workers is projected:

    T(N) ≈ ceil(batches / N) · (t_batch + t_task),

t_batch the compute time of a batch on one core and t_task the cluster's per-task overhead
(scheduling, serialization, result transfer), both measured here.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import twomass as tm
from twomass import tolerance

BASE = tm.Scenario()
SPREAD = {"err_JL": ("uniform", -0.3, 0.3), "err_JM": ("uniform", -0.2, 0.2),
          "err_Ks": ("normal", 0.0, 0.1), "backlash": ("uniform", 0.0, 0.03),
          "torque_limit": ("uniform", 0.8, 2.0)}
SPEC = {"overshoot": 0.5, "settling_time": 15.0, "stable": True}


def run(n, client=None):
    t0 = time.perf_counter()
    res = tolerance.monte_carlo(BASE, SPREAD, n, spec=SPEC, seed=1, client=client)
    return time.perf_counter() - t0, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--curve", type=int, default=20_000, help="samples per batch-size point")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    tm.warmup()
    run(2000)                                                  # imports, first batches
    cores = os.cpu_count()
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40,
                           env={"NUMBA_NUM_THREADS": "1"})
    client = Client(cluster)
    client.run(tm.warmup)
    run(4000, client)                                          # the workers' first batches
    n = args.samples
    runs = 2 * n                                               # two observers
    t_local, local = run(n)
    t_cluster, remote = run(n, client)
    assert remote.met == local.met, "the cluster's results differ from the local run's"
    print(f"{n:,} samples x 2 observers on {cores} cores")
    print(f"  local threads (baseline): {t_local:8.1f} s  {runs / t_local:8.0f} runs/s")
    print(f"  LocalCluster 2 x 1      : {t_cluster:8.1f} s  {runs / t_cluster:8.0f} runs/s")
    print(f"  cluster / local throughput: {t_local / t_cluster:.3f} (aim >= 0.8)")
    print("\nbatch-size curve (cluster, %d samples each):" % args.curve)
    default = tolerance.BATCH
    for b in (250, 500, 1000, 2000, 5000):
        tolerance.BATCH = b
        try:
            t, _ = run(args.curve, client)
        finally:
            tolerance.BATCH = default
        print(f"  batch {b:5d}: {2 * args.curve / t:8.0f} runs/s ({math.ceil(args.curve / b)} "
              f"tasks, {t:.2f} s)")
    # one batch on one core (a worker's cost), and the per-task overhead of the cluster
    cols = tolerance._draw(tolerance._check_spread(SPREAD), default, 1, 0)
    t_batch = float(np.median(list(client.run(_time_batch, BASE.to_dict(), cols).values())))
    batches = math.ceil(n / default)
    t_task = max(t_cluster * 2 / batches - t_batch, 0.0)      # 2 workers in parallel
    print(f"\none batch of {default} samples x 2 observers on one core: {t_batch:.3f} s; "
          f"cluster overhead per task: {1e3 * t_task:.1f} ms")
    for workers in (2, 8, 32, 128):
        T = math.ceil(batches / workers) * (t_batch + t_task)
        print(f"  projected {n:,} samples on {workers:3d} workers: {T:8.1f} s")
    client.close()
    cluster.close()


def _time_batch(base, cols):
    t0 = time.perf_counter()
    tolerance.run_batch(base, cols, ("fast", "slow"))
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
