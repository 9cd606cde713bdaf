"""Everything the dashboard shows, computed from one state with twomass (no UI code).

:func:`compute` returns plain dicts of numpy arrays ready to assign to Bokeh
ColumnDataSources, plus the gains tables and verdicts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import twomass as tm

OBSERVERS = ("fast", "slow")
N_FREQ = 400
TIME_COLUMNS = ("t", "omega_ref", "omega_M", "omega_L", "T_M", "T_s", "d_hat")


@dataclass
class Results:
    """Source data per observer plus the shared PI baseline."""

    time: dict = field(default_factory=dict)       # observer -> {column: array}
    freq: dict = field(default_factory=dict)       # observer -> {column: array}
    poles: dict = field(default_factory=dict)      # observer -> {"nominal": {...}, "real": {...}}
    gains: dict = field(default_factory=dict)      # observer -> list of (name, value, eq)
    verdict: dict = field(default_factory=dict)    # observer -> text
    marks: dict = field(default_factory=dict)      # omega_a, omega_r, torque_limit
    metrics: dict = field(default_factory=dict)    # observer -> metrics dict (incl. "pi")


def frequency_grid(scenario: tm.Scenario) -> np.ndarray:
    """Log grid that depends only on J_total and K_s, so zoom survives R0 changes (rad/s)."""
    base = math.sqrt(scenario.K_s / scenario.J_total)
    return np.logspace(-2, 2.5, N_FREQ) * base


def _db(h):
    with np.errstate(divide="ignore"):
        return (20 * np.log10(np.abs(h))).astype(np.float32)


def _deg(h):
    return np.degrees(np.unwrap(np.angle(h))).astype(np.float32)


def _poles(p):
    # a handful of numbers: plain lists travel inline (a numpy column costs a websocket buffer)
    return {"x": p.real.tolist(), "y": p.imag.tolist()}


def _fmt(v):
    if isinstance(v, (tuple, list, np.ndarray)):
        return ", ".join(f"{x:.4g}" for x in v)
    if v is None:
        return "–"
    return f"{v:.5g}"


def gains_table(observer: str, design, loop: tm.ClosedLoop) -> list[tuple[str, str, str]]:
    """(quantity, value, equation) rows of the gains panel."""
    m = loop.margins()
    gm = "∞" if math.isinf(m.gain_margin) else f"{m.gain_margin:.4g} ({20 * math.log10(m.gain_margin):.3g} dB)"
    pm = "∞" if math.isinf(m.phase_margin) else f"{m.phase_margin:.4g}°"
    rows = []
    if observer == "fast":
        obs = loop.observer
        rows += [("K", _fmt(design.K), "eq. (9)"), ("H", _fmt(design.H), "eqs. (8), (20)"),
                 ("R = J_L/J_M", _fmt(design.R), "eq. (20)"),
                 ("ω_o", _fmt(obs.omega_o), "ratio · ω_r, eq. (3)")]
    else:
        rows += [("r", _fmt(design.r), "eq. (38)"), ("ω_o", _fmt(design.omega_o), "eq. (39) · ω_a"),
                 ("ω_c", _fmt(design.omega_c), "eq. (43) · ω_a")]
    rows += [("Kp", _fmt(design.Kp), "eq. (25)" if observer == "fast" else "eq. (42) · J ω_a"),
             ("KI", _fmt(design.KI), "eq. (26)" if observer == "fast" else "Kp ω_c, eq. (29)"),
             ("τ", _fmt(design.tau), "eq. (24)" if observer == "fast" else "eq. (36) / ω_a"),
             ("γ nominal", _fmt(design.gamma), "eqs. (17)-(19)" if observer == "fast" else "eqs. (32)-(35)"),
             ("γ real loop", _fmt(loop.gamma), "model error, finite ω_o"),
             ("gain margin", gm, "real loop"), ("phase margin", pm, "real loop")]
    return rows


def compute(state) -> Results:
    """All dashboard data for a DashboardState (raises ValueError for invalid combinations)."""
    res = Results()
    scen = {o: state.scenario(o) for o in OBSERVERS + ("pi",)}
    base = scen["fast"]
    w = frequency_grid(base)
    real = base.real_plant()
    res.marks = {"omega_a": real.omega_a, "omega_r": real.omega_r,
                 "torque_limit": base.torque_limit}
    pi_loop = scen["pi"].loop()
    pi_fr = pi_loop.frequency_response(w, ("ref_to_omega_L", "load_to_omega_L"))
    pi_sim = tm.simulate(scen["pi"])
    res.metrics["pi"] = pi_sim.metrics
    for o in OBSERVERS:
        s = scen[o]
        loop = s.loop()
        fr = loop.frequency_response(w, ("plant_bare", "plant_observed", "ref_to_omega_L",
                                         "load_to_omega_L"))
        res.freq[o] = {
            "w": w.astype(np.float32),
            "bare_db": _db(fr["plant_bare"]), "bare_deg": _deg(fr["plant_bare"]),
            "obs_db": _db(fr["plant_observed"]), "obs_deg": _deg(fr["plant_observed"]),
            "ref_db": _db(fr["ref_to_omega_L"]), "load_db": _db(fr["load_to_omega_L"]),
            "pi_ref_db": _db(pi_fr["ref_to_omega_L"]), "pi_load_db": _db(pi_fr["load_to_omega_L"]),
        }
        design = s.design()
        res.poles[o] = {"nominal": _poles(s.loop(real=False).poles), "real": _poles(loop.poles)}
        sim = tm.simulate(s)
        res.time[o] = {c: getattr(sim, c) for c in TIME_COLUMNS}
        res.time[o]["pi_omega_L"] = pi_sim.omega_L
        res.time[o]["pi_T_M"] = pi_sim.T_M
        res.metrics[o] = sim.metrics
        res.gains[o] = gains_table(o, design, loop)
        stable_lin = loop.stable
        worst = float(np.max(loop.poles.real))
        nl = "stable" if sim.metrics["stable"] else "NOT stable (limit cycle or divergence)"
        res.verdict[o] = (f"linear real loop {'stable' if stable_lin else 'UNSTABLE'} "
                          f"(max Re = {worst:.3g}); nonlinear simulation {nl}")
    return res
