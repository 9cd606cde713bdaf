"""Independent reference of the nonlinear model: plain-Python right-hand side + solve_ivp.

Written from the model statement (issue 3 / twomass.simulate docstring), not from the
kernel: the states are ω_M, ω_L, θ, x_I, z and every nonlinearity is evaluated directly.
Used by the accuracy tests and by benchmarks/bench_sim.py.
"""
from __future__ import annotations


import numpy as np
from scipy.integrate import solve_ivp


def controller_data(scenario):
    """(a, b, J_n, ω_o, Kp, KI) of the scenario's observer, from the design formulas."""
    nominal = scenario.nominal_plant()
    d = scenario.design()
    if scenario.observer == "fast":
        return d.K, 1.0 - d.K, nominal.J_M, scenario.fast_cutoff_ratio * nominal.omega_r, d.Kp, d.KI
    if scenario.observer == "slow":
        return 1.0, 1.0, d.r * nominal.J_M, d.omega_o, d.Kp, d.KI
    return 1.0, 0.0, nominal.J_M, scenario.fast_cutoff_ratio * nominal.omega_r, d.Kp, d.KI


def make_rhs(scenario):
    """Right-hand side f(t, x, T_L) and an output function of the continuous model."""
    real = scenario.real_plant()
    J_M, J_L, K_s = real.J_M, real.J_L, real.K_s
    a, b, J_n, w_o, Kp, KI = controller_data(scenario)
    bl, lim, ref = scenario.backlash, scenario.torque_limit, scenario.ref_step
    aw = scenario.anti_windup

    def torques(x):
        w_M, w_L, th, x_I, z = x
        dz = th - bl if th > bl else (th + bl if th < -bl else 0.0)
        T_s = K_s * dz
        u = Kp * (ref - w_M) + KI * x_I
        d_hat = z - w_o * J_n * w_M
        T_cmd = a * u + b * d_hat
        T_M = min(max(T_cmd, -lim), lim)
        return T_M, T_s, T_cmd, d_hat

    def rhs(t, x, T_L):
        w_M, w_L, th, x_I, z = x
        T_M, T_s, T_cmd, _ = torques(x)
        e = ref - w_M
        dx_I = e + ((T_M - T_cmd) / (a * Kp) if aw else 0.0)
        return [(T_M - T_s) / J_M, (T_s - T_L) / J_L, w_M - w_L, dx_I,
                w_o * (T_M + w_o * J_n * w_M - z)]

    return rhs, torques


def reference(scenario, t_eval, *, method="DOP853", rtol=1e-13, atol=1e-14):
    """Integrate in two pieces split at the load step; returns (ω_M, ω_L) on t_eval."""
    rhs, _ = make_rhs(scenario)
    t_d, t_end = scenario.disturbance_time, scenario.t_end
    x = np.zeros(5)
    out = np.full((2, len(t_eval)), np.nan)
    pieces = [(0.0, t_d, 0.0), (t_d, t_end, scenario.disturbance_step)]
    for t0, t1, T_L in pieces:
        if t1 <= t0:
            continue
        mask = (t_eval >= t0) & (t_eval <= t1)
        sol = solve_ivp(rhs, (t0, t1), x, method=method, rtol=rtol, atol=atol,
                        dense_output=True, args=(T_L,))
        if not sol.success:
            raise RuntimeError(sol.message)
        if mask.any():
            out[:, mask] = sol.sol(t_eval[mask])[:2]
        x = sol.y[:, -1]
    return out


def max_error(scenario, result, **kw):
    """max |ω_M, ω_L error| of a twomass SimResult against the reference."""
    ref = reference(scenario, result.t, **kw)
    return float(max(np.max(np.abs(result.omega_M - ref[0])),
                     np.max(np.abs(result.omega_L - ref[1]))))
