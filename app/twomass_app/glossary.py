"""Every symbol on the screen, explained where it stands: definition, unit, equation.

The texts are the hover help of the tables' rows (a ``title`` on the row's header cell), of
the controls (Panel's ``description``: the "?" beside a label) and of the figures (the "ⓘ"
beside each legend, naming both axes with their units). Equation numbers are the paper's.
"""
from __future__ import annotations

#: Rows of the gains tables and the comparison table: label -> help.
ROWS = {
    "K": "K: the fast observer's input gain; the motor then acts as the virtual inertia "
         "J_M0/K (eqs. 6, 9). Dimensionless.",
    "H": "H: resonance ratio, the closed inner loop's resonance over the antiresonance "
         "ω_a (eqs. 8, 20); Manabe's polynomial gives 0.8√5 ≈ 1.789. Dimensionless.",
    "R = J_L/J_M": "R: the inertia ratio the PI sees, J_L over the virtual motor inertia "
                   "J_M0/K (eq. 20). Dimensionless.",
    "ω_o": "ω_o: the observer's cut-off frequency, rad/s (fast: a multiple of ω_r, eq. 3; "
           "slow: eq. 39 times ω_a).",
    "r": "r: the slow observer's nominal inertia as a multiple of J_M0 (eq. 38: r = p = "
         "1 + R0). Dimensionless.",
    "ω_c": "ω_c: the PI's corner frequency KI/Kp of the slow design, rad/s (eq. 43).",
    "notch centre ω_n": "ω_n: the notch's centre frequency, rad/s: the nominal resonance ω_r "
                        "(eq. 3), twomass's rule for the PI + notch baseline.",
    "notch depth": "The notch's gain at its centre, ζ_z/ζ_p, in dB (−20 dB in twomass's rule): "
                   "finite, so an error in ω_r leaves no pole-zero cancellation on the axis.",
    "notch width ζ_p": "ζ_p: the damping of the notch's poles (dimensionless): its −3 dB band is "
                       "about 2 ζ_p ω_n wide; 0.5 attenuates ≥ 12.8 dB over ω_r ± 10 %.",
    "Kp": "Kp: the PI's proportional gain, N m per rad/s (eqs. 25, 42).",
    "KI": "KI: the PI's integral gain, N m per rad (eqs. 26, 29).",
    "τ": "τ: equivalent time constant a_1/a_0 of the characteristic polynomial, s "
         "(eqs. 24, 36): the speed of the response.",
    "γ nominal": "γ_i: stability indices a_i²/(a_{i-1} a_{i+1}) of the designed "
                 "characteristic polynomial (eqs. 17-19, 32-35); Manabe's: 2.5, 2, 2.",
    "γ real loop": "γ_i of the real loop's characteristic polynomial: with the model errors "
                   "and the finite observer cut-off (no CDM form for a sampled loop).",
    "gain margin": "How far the loop gain may change before the closed loop is unstable: "
                   "a factor (and dB); a conditionally stable loop has a lower and an upper "
                   "bound (Nyquist criterion, Stability tab).",
    "phase margin": "180° plus the phase of the open loop L where |L| = 1, degrees "
                    "(Stability tab, ○).",
    "gain margin, measured plant": "The gain margin of this column's controller with the "
                                   "plant replaced by the loaded measurement (Identify tab): "
                                   "crossings of ∠L = −180° found on the measured "
                                   "frequencies, interpolated in log ω; none outside them.",
    "phase margin, measured plant": "The phase margin of this column's controller on the "
                                    "loaded measurement (Identify tab): |L| = 1 found on the "
                                    "measured frequencies. A delay in the measurement shows "
                                    "here and not in the model's margin.",
    "open-loop unstable poles": "P: poles of the open loop L in the right half plane; N: "
                                "its Nyquist plot's counter-clockwise turns round −1. "
                                "Stable exactly when N = P.",
    "overshoot / settling": "Overshoot: largest ω_L above the reference step, in % of it. "
                            "Settling: time from which ω_L stays within ±2 % of the "
                            "reference, s. PI: the plain PI without observer.",
    "load dip / recovery": "Load dip: largest fall of ω_L after the load torque step, rad/s. "
                           "Recovery: time after the step until ω_L is back within ±2 % "
                           "for good, s.",
    "verdict": "Linear: from the real loop's closed-loop poles (max Re < 0: stable; 'max "
               "Re' in 1/s). Nonlinear: the simulation with backlash and torque limit.",
    "note": "What the plots show for this loop (a sampled loop, the real loop's CDM form).",
    # the comparison table (twomass.compare.COMPARED labels)
    "overshoot of ω_L": "Largest ω_L above the reference step, in % of the step.",
    "settling time (±2 %)": "Time from which ω_L stays within ±2 % of the reference, s.",
    "load-step dip of ω_L": "Largest fall of ω_L after the load torque step, rad/s.",
    "recovery after the load step": "Time after the load step until ω_L is back within ±2 % "
                                    "of the reference for good, s.",
    "peak motor torque": "Largest |T_M| of the simulation, N m (at most the torque limit).",
    "time at the torque limit": "Share of the simulated time with T_M at the torque limit, %.",
    "stability margin (−max Re, real loop)": "Decay rate of the slowest closed-loop mode of "
                                             "the real loop, −max Re(pole), 1/s: larger "
                                             "decays faster.",
}

#: Controls: state field -> help (definition, unit, equation).
CONTROLS = {
    "inertia_ratio": "R0 = J_L / J_M0: load over motor inertia of the nominal plant (eq. 5). "
                     "Dimensionless; the paper simulates 0.2, 1, 2, 5.",
    "err_JL": "Model error of the load inertia: real J_L = nominal × (1 + error), in %.",
    "err_JM": "Model error of the motor inertia: real J_M = nominal × (1 + error), in %.",
    "err_Ks": "Model error of the shaft stiffness: real K_s = nominal × (1 + error), in %.",
    "J_total": "J_M + J_L, the nominal total inertia, kg m² (1 in the paper's normalization).",
    "K_s": "Shaft stiffness K_s, N m/rad (eq. 2; 1 in the paper's normalization).",
    "shaft_damping": "Shaft damping c_s of the real plant, N m s/rad: the shaft torque is "
                     "K_s θ + c_s (ω_M − ω_L) while the shaft is in contact, 0 in the backlash "
                     "gap. The designs assume none (the paper's plant).",
    "friction_M": "Viscous friction B_M of the real motor, N m s/rad: a torque −B_M ω_M. "
                  "The designs assume none.",
    "friction_L": "Viscous friction B_L of the real load, N m s/rad: a torque −B_L ω_L. "
                  "The designs assume none.",
    "backlash": "Backlash b: the shaft transmits no torque while |twist| < b, rad (Fig. 13: "
                "±0.01).",
    "torque_limit": "Motor torque limit ±, N m (Fig. 13: 1.2).",
    "ref_step": "Speed reference step at t = 0, rad/s.",
    "disturbance_step": "Load torque step T_L, N m.",
    "disturbance_time": "Time of the load torque step, s (the paper: 25 s).",
    "t_end": "Simulated time, s.",
    "fast_cutoff_ratio": "The fast observer's cut-off ω_o as a multiple of the nominal "
                         "resonance ω_r (eq. 3; the paper's ideal observer is ∞).",
    "slow_r": "The slow observer's nominal inertia r·J_M0: r as a multiple of J_M0 "
              "(eq. 38: r = p = 1 + R0 makes the normalized design constant).",
    "computation_delay": "A real drive applies the torque it computes at one sample from the "
                         "next: a delay of one controller period T, s (needs a sample time "
                         "> 0). The observer is fed the torque applied.",
    "discretization": "How the observer runs at a sample time > 0. ω_M held: the continuous "
                      "filter with ω_M held over the period (its inertia grows with ω_o·T, "
                      "dimensionless: "
                      "the fast observer fails from T ≈ 0.04 s at R0 = 1). Exact ZOH model: "
                      "d̂ from the motor's exact sampled model, inertia J_n at any period "
                      "(stable to T ≈ 0.55 s there).",
    "anti_windup": "Back-calculation anti-windup of the PI integrator while the torque is "
                   "limited.",
    "sample_time": "Controller period T, s (0: continuous). The observer and the PI run at "
                   "t = kT, the torque is held in between.",
    "fast_H": "The fast design's resonance ratio H (eqs. 8, 20); from the indices: Hori's "
              "0.8√5 ≈ 1.789; Yuki: √5.",
    "gamma1": "Target stability index γ_1 (eqs. 17, 32); Manabe: 2.5.",
    "gamma2": "Target stability index γ_2 (eqs. 18, 33); Manabe: 2.",
    "gamma3": "Target stability index γ_3 (eqs. 19, 34); Manabe: 2.",
    "reference_path": "PI: the speed error enters Kp and KI; I-P: the reference enters the "
                      "integrator only (no PI zero, less overshoot; same poles).",
    "annotations": "Mark the metrics on the speed plots: the overshoot's peak, the ±2 % band, "
                   "the settling and recovery times, the load dip.",
    "machine": "Motor, shaft and load as wheels and a spring, with the observer's block "
               "diagram, animated from the simulated speeds ω_M, ω_L (rad/s) and the twist θ "
               "(rad) (Figs. 3, 6, 11); a time cursor shared with the speed and torque plots.",
}
