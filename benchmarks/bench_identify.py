"""Accuracy and speed of twomass.identify on synthetic responses (issue 16).

Run:  python benchmarks/bench_identify.py [--seeds 100] [--markdown]

The issue's case: 200 log-spaced points over 0.1 - 10 ω_r, complex noise of RMS
|G| 10^(-30/20) at each point (30 dB SNR), a delay of 0.2 rad at ω_r, 100 noise seeds, for
three plants (R0 = 1, the paper's; R0 = 10; the mill of ``twomass.examples``). For each of
J_M, J_L, K_s: in how many seeds the estimate is within 2 % of the truth, and in how many the
truth lies inside the 95 % interval; the worst error; the time per fit.

Baseline, measured in the same run: the starting estimate of step 1 alone (the dip, the peak
and the low band: ``twomass.identification._start``). The ratio columns are the least squares'
worst error and time over the baseline's.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

import twomass as tm
from twomass.identification import _first_mode, _start, model_response
from twomass.measurement import FrequencyResponse

PLANTS = {"R0 = 1 (paper)": tm.TwoMassPlant(0.5, 0.5, 1.0, c_s=0.02),
          "R0 = 10": tm.TwoMassPlant(1 / 11, 10 / 11, 1.0, c_s=0.005),
          "mill (R0 = 3)": tm.TwoMassPlant(0.5, 1.5, 1e4, c_s=2.0)}
NAMES = ("J_M", "J_L", "K_s")


def measurement(p: tm.TwoMassPlant, seed: int, snr_db: float = 30.0, n: int = 200):
    w = p.omega_r * np.logspace(-1, 1, n)
    tau = 0.2 / p.omega_r
    rng = np.random.default_rng(seed)
    noise = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / math.sqrt(2)
    h = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s, tau) * (1 + 10 ** (-snr_db / 20) * noise)
    return FrequencyResponse(w, h), tau


def run(seeds: int) -> list[dict]:
    rows = []
    for label, p in PLANTS.items():
        true = {"J_M": p.J_M, "J_L": p.J_L, "K_s": p.K_s}
        within, inside = dict.fromkeys(NAMES, 0), dict.fromkeys(NAMES, 0)
        worst, worst_start = dict.fromkeys(NAMES, 0.0), dict.fromkeys(NAMES, 0.0)
        t_fit, t_start = [], []
        for seed in range(seeds):
            fr, _ = measurement(p, seed)
            t0 = time.perf_counter()
            x0 = _start(fr, *_first_mode(fr))
            t_start.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            fit = tm.identify(fr)
            t_fit.append(time.perf_counter() - t0)
            start = dict(zip(NAMES, np.exp(x0[:3])))
            for k in NAMES:
                err = abs(fit.values[k] / true[k] - 1)
                within[k] += err <= 0.02
                lo, hi = fit.ci[k]
                inside[k] += lo <= true[k] <= hi
                worst[k] = max(worst[k], err)
                worst_start[k] = max(worst_start[k], abs(start[k] / true[k] - 1))
        rows.append({"plant": label, "within": within, "inside": inside, "worst": worst,
                     "worst_start": worst_start, "t_fit": np.array(t_fit),
                     "t_start": np.array(t_start), "seeds": seeds})
    return rows


def table(rows, markdown: bool) -> str:
    head = ["plant", "param", "within 2 %", "truth in 95 % CI", "worst error",
            "baseline worst", "error ratio", "fit median / max (ms)", "time ratio"]
    out = []
    for r in rows:
        ratio_t = np.median(r["t_fit"]) / np.median(r["t_start"])
        for k in NAMES:
            out.append([r["plant"], k, f"{r['within'][k]}/{r['seeds']}",
                        f"{r['inside'][k]}/{r['seeds']}", f"{100 * r['worst'][k]:.2f} %",
                        f"{100 * r['worst_start'][k]:.1f} %",
                        f"{r['worst'][k] / r['worst_start'][k]:.3f}",
                        f"{1e3 * np.median(r['t_fit']):.1f} / {1e3 * r['t_fit'].max():.1f}",
                        f"{ratio_t:.0f}"])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(row) + " |" for row in out]
        return "\n".join(lines)
    widths = [max(len(h), *(len(row[i]) for row in out)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head)] + [fmt.format(*row) for row in out])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    tm.identify(measurement(PLANTS["R0 = 1 (paper)"], 0)[0])        # imports, first call
    rows = run(args.seeds)
    print(table(rows, args.markdown))
    ok = all(min(r["within"].values()) >= 0.9 * r["seeds"]
             and min(r["inside"].values()) >= 0.9 * r["seeds"]
             and r["t_fit"].max() <= 1.0 for r in rows)
    print(f"\nissue 16 target (within 2 % and the truth inside the 95 % interval in "
          f">= 90 %, <= 1 s per fit): {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
