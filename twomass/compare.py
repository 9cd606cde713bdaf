"""Which observer does better, metric by metric: the comparison the paper draws from its figures.

:func:`compare_observers` takes the metrics of two simulations (:func:`twomass.compute_metrics`)
and the real loops' slowest pole, and says for each metric which observer is better and by
how much. The numbers only: the reasons from the theory are the dashboard's text.

References
----------
.. [1] Y. Hori, "Comparison of Torsional Vibration Controls based on the Fast and Slow
       Disturbance Observers", section 5 (simulation results) and the conclusion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MetricVerdict", "compare_observers", "COMPARED", "TIE"]

#: Metrics compared, in order: key -> (label, unit, kind). ``kind``: "fraction" (shown in %,
#: compared in percentage points), "time", "size" (lower is better) or "rate" (higher is better).
COMPARED = {
    "overshoot": ("overshoot of ω_L", "%", "fraction"),
    "settling_time": ("settling time (±2 %)", "s", "time"),
    "dip": ("load-step dip of ω_L", "rad/s", "size"),
    "recovery_time": ("recovery after the load step", "s", "time"),
    "peak_torque": ("peak motor torque", "N m", "size"),
    "saturation_fraction": ("time at the torque limit", "%", "fraction"),
    "decay_rate": ("stability margin (−max Re, real loop)", "1/s", "rate"),
}
#: Relative difference (or, for fractions, percentage points / 100) under which neither is
#: better.
TIE = 0.02


@dataclass(frozen=True)
class MetricVerdict:
    """One metric of the two observers, and which one does better.

    Attributes
    ----------
    metric : str
        Key of :data:`COMPARED`.
    label, unit : str
        What it is, and its unit ("%" for fractions: the values are still fractions).
    fast, slow : float
        The values (``inf`` for a time never reached).
    better : {"fast", "slow", "neither"}
        "neither" when they differ by less than :data:`TIE`, or neither reaches it.
    how_much : str
        The difference in words ("6.7 points lower", "48 % shorter", "2.1× faster decay").
    """

    metric: str
    label: str
    unit: str
    fast: float
    slow: float
    better: str
    how_much: str


def _verdict_lower(a: float, b: float, kind: str) -> tuple[str, str]:
    """``(better, how_much)`` for a metric where lower is better (a: fast, b: slow)."""
    if math.isinf(a) and math.isinf(b):
        return "neither", "neither reaches it"
    if math.isinf(a) or math.isinf(b):
        return ("slow" if math.isinf(a) else "fast"), "only it reaches it"
    lo, hi = min(a, b), max(a, b)
    if kind == "fraction":
        diff = hi - lo                              # percentage points / 100
        if diff < TIE:
            return "neither", f"within {TIE * 100:.0f} points"
        return ("fast" if a < b else "slow"), f"{diff * 100:.1f} points lower"
    if hi == 0 or (hi - lo) / hi < TIE:
        return "neither", f"within {TIE:.0%}"
    word = "shorter" if kind == "time" else "smaller"
    return ("fast" if a < b else "slow"), f"{(1 - lo / hi):.0%} {word}"


def _verdict_rate(a: float, b: float) -> tuple[str, str]:
    """``(better, how_much)`` for a decay rate (higher is better; ≤ 0 is not stable)."""
    if a <= 0 and b <= 0:
        return "neither", "neither loop is stable"
    if a <= 0 or b <= 0:
        return ("slow" if a <= 0 else "fast"), "only its loop is stable"
    lo, hi = min(a, b), max(a, b)
    if (hi - lo) / hi < TIE:
        return "neither", f"within {TIE:.0%}"
    return ("fast" if a > b else "slow"), f"{hi / lo:.2g}× faster decay"


def compare_observers(fast: dict, slow: dict, fast_max_re: float,
                      slow_max_re: float) -> tuple[MetricVerdict, ...]:
    """Metric by metric, which observer does better.

    Parameters
    ----------
    fast, slow : dict
        Metrics of each observer's simulation (:func:`twomass.compute_metrics`: overshoot and
        saturation as fractions, times in s, dip in rad/s, torque in N m, ``stable``).
    fast_max_re, slow_max_re : float
        Largest real part of each real loop's closed-loop poles (1/s, s-plane; for a sampled
        loop its poles as log(z)/T): their negatives are the decay rates compared.

    Returns
    -------
    tuple of MetricVerdict
        In the order of :data:`COMPARED`. A simulation that is not stable (a limit cycle or a
        divergence) makes every simulated metric go to the other observer ("only it is
        stable"), or to neither when both are not.

    Raises
    ------
    ValueError
        A metric missing or NaN (the message names it).

    Examples
    --------
    >>> fast = dict(overshoot=0.477, settling_time=6.43, dip=0.764, recovery_time=7.8,
    ...             peak_torque=1.2, saturation_fraction=0.01, stable=True)
    >>> slow = dict(overshoot=0.544, settling_time=12.4, dip=0.724, recovery_time=10.2,
    ...             peak_torque=1.2, saturation_fraction=0.0, stable=True)
    >>> for v in compare_observers(fast, slow, -0.607, -0.413):
    ...     print(f"{v.metric}: {v.better}, {v.how_much}")
    overshoot: fast, 6.7 points lower
    settling_time: fast, 48% shorter
    dip: slow, 5% smaller
    recovery_time: fast, 24% shorter
    peak_torque: neither, within 2%
    saturation_fraction: neither, within 2 points
    decay_rate: fast, 1.5× faster decay
    """
    values = {}
    for o, m in (("fast", fast), ("slow", slow)):
        for key in COMPARED:
            if key == "decay_rate":
                continue
            v = m.get(key)
            if v is None or not isinstance(v, (int, float)) or math.isnan(v):
                raise ValueError(f"the {o} observer's metric {key!r} is missing or NaN: {v!r}")
            values[o, key] = float(v)
    for o, x in (("fast", fast_max_re), ("slow", slow_max_re)):
        if not isinstance(x, (int, float)) or math.isnan(x):
            raise ValueError(f"the {o} observer's max Re of the poles is not a number: {x!r}")
        values[o, "decay_rate"] = -float(x)
    stable = {"fast": bool(fast.get("stable", True)), "slow": bool(slow.get("stable", True))}
    out = []
    for key, (label, unit, kind) in COMPARED.items():
        a, b = values["fast", key], values["slow", key]
        if kind == "rate":
            better, how = _verdict_rate(a, b)
        elif not (stable["fast"] and stable["slow"]):
            better = ("neither" if not (stable["fast"] or stable["slow"])
                      else "fast" if stable["fast"] else "slow")
            how = "neither simulation is stable" if better == "neither" else "only it is stable"
        else:
            better, how = _verdict_lower(a, b, kind)
        out.append(MetricVerdict(key, label, unit, a, b, better, how))
    return tuple(out)
