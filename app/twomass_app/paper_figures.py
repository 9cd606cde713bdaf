"""The paper's simulation figures as guided presets: what each one shows, and what to look at.

Hori's section 5 simulates both observers at four inertia ratios, R0 = 0.2, 1, 2, 5, with the
model errors, backlash (±0.01) and torque limit (±1.2) of Fig. 13: Fig. 14(a)-(d) the fast
observer, Fig. 15(a)-(d) the slow one. Each figure here is the dashboard's defaults (which are
Fig. 13's) with its inertia ratio and its observer shown alone; the caption gives the paper's
point and where on the screen to see it. The numbers that go with a caption are computed
(:func:`facts`), never written here.

References
----------
.. [1] Y. Hori, "Comparison of Torsional Vibration Controls based on the Fast and Slow
       Disturbance Observers", section 5 (Figs. 13-15) and the conclusion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PaperFigure:
    """One simulation figure of the paper.

    Attributes
    ----------
    key : str
        Its URL value (``?figure=14a``).
    title : str
    observer : {"fast", "slow"}
    inertia_ratio : float
        R0 of the figure.
    look : str
        What to look at, and in which tab.
    """

    key: str
    title: str
    observer: str
    inertia_ratio: float
    look: str


FIGURES = (
    PaperFigure("14a", "Fig. 14(a): fast observer, R0 = 0.2", "fast", 0.2,
                "The paper's one weak case: a slight degradation at this extremely small inertia "
                "ratio. In the torque plot, the motor torque T_M turns negative for a while just "
                "after the load step at t = 25 s: below R0 = 11/5 = 2.2 disturbance rejection and "
                "vibration suppression are not consistent requirements (section 5)."),
    PaperFigure("14b", "Fig. 14(b): fast observer, R0 = 1", "fast", 1.0,
                "Resonance ratio control at work: the observer makes the motor look J_M0/K "
                "(eq. 9), which sets the resonance ratio H = ω_r/ω_a of Manabe's polynomial "
                "(eqs. 8, 20). Frequency responses tab: the plant seen by the PI ('with "
                "observer') has its resonance moved, to H times its antiresonance. Time "
                "responses: the step and the load step without shaft oscillation."),
    PaperFigure("14c", "Fig. 14(c): fast observer, R0 = 2", "fast", 2.0,
                "The same design at twice the load inertia: the time responses keep their "
                "shape, the paper's point that the fast observer works over a wide range of "
                "inertia ratio. R0 = 2 is still just below 11/5: compare T_M after the load step "
                "with Fig. 14(a)."),
    PaperFigure("14d", "Fig. 14(d): fast observer, R0 = 5", "fast", 5.0,
                "A heavy load (R0 above 11/5): K < 1, the observer makes the motor look heavier. "
                "Look at the settling time and the load dip next to Fig. 14(b): the response "
                "keeps its shape, only slower in absolute time."),
    PaperFigure("15a", "Fig. 15(a): slow observer, R0 = 0.2", "slow", 0.2,
                "The slow observer at a small inertia ratio: its robustness is weakest here "
                "because γ_4 (eq. 37) is small when p = 1 + R0 is small. Compare the real "
                "loop's poles with the nominal design's (Poles tab) and the overshoot with "
                "Fig. 14(a)."),
    PaperFigure("15b", "Fig. 15(b): slow observer, R0 = 1", "slow", 1.0,
                "The slow observer does not move the resonant frequency but damps it strongly: "
                "Frequency responses tab, the plant with and without the observer peak at the "
                "same ω, the observed one far lower. The whole of the motor-side disturbance "
                "is compensated, with a slow observer that sees the load."),
    PaperFigure("15c", "Fig. 15(c): slow observer, R0 = 2", "slow", 2.0,
                "A larger inertia ratio gives a larger γ_4 (eq. 37): more robust to the model "
                "errors and the backlash. Compare the overshoot and the real loop's γ with "
                "Fig. 15(a)."),
    PaperFigure("15d", "Fig. 15(d): slow observer, R0 = 5", "slow", 5.0,
                "The largest γ_4 of the four: the most robust slow design, and the paper's "
                "warning that too big γ_4 may mean an over-specification: look at the settling "
                "and recovery times next to Fig. 14(d)."),
)
#: URL values of the figures, "none" first (no figure followed).
KEYS = ("none",) + tuple(f.key for f in FIGURES)
BY_KEY = {f.key: f for f in FIGURES}


def facts(figure: PaperFigure, results) -> str:
    """The numbers that go with a figure's caption, from the current results.

    Parameters
    ----------
    figure : PaperFigure
    results : compute.Results
        The dashboard's results (its ``metrics``, ``time`` and ``facts`` of the observer).

    Returns
    -------
    str
        One line: the design's K and H (fast) or r and γ_4 (slow), the step and load-step
        metrics, and the lowest motor torque in the 5 s after the load step.
    """
    o = figure.observer
    m, t = results.metrics[o], results.time[o]
    d = results.facts.get(o, {})
    parts = ([f"K = {d['K']:.3g}", f"H = {d['H']:.3g}"] if o == "fast" and "K" in d else
             [f"r = {d['r']:.3g}", f"γ_4 = {d['gamma'][3]:.3g}"]
             if "r" in d and len(d.get("gamma", ())) > 3 else [])

    def fmt(v, unit):
        return "never (∞)" if math.isinf(v) else f"{v:.3g} {unit}"

    parts += [f"overshoot {m['overshoot']:.1%}", f"settling {fmt(m['settling_time'], 's')}",
              f"load dip {m['dip']:.3g} rad/s", f"recovery {fmt(m['recovery_time'], 's')}"]
    tt, tm_ = np.asarray(t["t"], dtype=float), np.asarray(t["T_M"], dtype=float)
    td = results.facts.get("disturbance_time")
    if td is not None:
        after = (tt >= td) & (tt <= td + 5.0) & np.isfinite(tm_)
        if after.any():
            parts.append(f"lowest T_M in the 5 s after the load step {tm_[after].min():.3g} N m")
    return "here: " + ", ".join(parts)
