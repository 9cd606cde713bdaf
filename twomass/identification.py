"""Identify a two-mass plant (J_M, J_L, K_s, c_s and a delay) from its measured T_M -> ω_M.

The model is the plant of :mod:`twomass.plant` with shaft damping and no friction, seen from
the motor, times a pure delay τ (the drive's current loop and computation)::

    G(s) = e^(-sτ) (J_L s^2 + c_s s + K_s) / (s (J_M J_L s^2 + c_s J s + K_s J)),  J = J_M + J_L

(:meth:`TwoMassPlant.motor_polynomials` with B_M = B_L = 0). Its undamped dip and peak are the
anti-resonance ω_a = √(K_s/J_L) (eq. 4) and the resonance ω_r = √(K_s J / (J_M J_L)) (eq. 3),
and ω_r²/ω_a² = 1 + R0 (eq. 5).

Method (:func:`identify`):

1. **Start from the peaks.** The inertia-normalized response ω|G| is 1/J below ω_a and 1/J_M
   above ω_r, with a dip at ω_a and a peak at ω_r. The first dip of at least
   :data:`PROMINENCE_DB` followed by a peak gives R0 = (ω_r/ω_a)² - 1 (eq. 5), the low band
   gives J, hence J_M = J/(1+R0), J_L = J - J_M, K_s = J_L ω_a² (eq. 4); the peak's height gives
   c_s ≈ R0 J_M J_L / (J² |G(jω_r)|) (derived: at s = jω_r the real parts of D cancel,
   D = j c_s J ω_r, N_L ≈ -K_s R0). The phase left over after this model gives the delay
   (its slope against ω).
2. **Fit the band of the first mode.** Points beyond the geometric mean of ω_r and a second
   dip (the next mode's anti-resonance, outside the model) are left out.
3. **Weighted nonlinear least squares on the complex log response**: the residual
   ln(G_model / G_measured) = Δ ln|G| + j Δ∠G (its phase wrapped to ±π) weighted by
   √(γ²/(1-γ²)) from the coherence (:attr:`FrequencyResponse.weights`), in the parameters
   ln J_M, ln J_L, ln K_s, c_s, τ (``scipy.optimize.least_squares``, trust-region reflective,
   c_s, τ ≥ 0) [1]_. A few starts of c_s about the peak's estimate; the best is kept.
4. **95 % confidence intervals** from the Jacobian: cov = s² (JᵀJ)⁻¹ with
   s² = Σr²/(m - p), Student's t quantile on m - p degrees of freedom; for the inertias and the
   stiffness the interval of their logarithm (so it stays > 0) [2]_.
5. **Fit quality** ``nrmse_db`` = 20 log₁₀ √(Σ w² |G_model/G_measured - 1|² / Σ w²) over the
   fitted points, with the weights w of step 3: a relative error per point, so -30 dB is 3 %,
   the level of 30 dB SNR noise.

References
----------
.. [1] R. Pintelon and J. Schoukens, *System Identification: A Frequency Domain Approach*,
       2nd ed., Wiley-IEEE Press, 2012, ch. 7 (weighted nonlinear least squares of frequency
       response data; the logarithmic error).
.. [2] G. A. F. Seber and C. J. Wild, *Nonlinear Regression*, Wiley, 1989, sec. 5.1 (asymptotic
       confidence intervals from the Jacobian).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .measurement import FrequencyResponse, MeasurementError, read_measurement
from .plant import TwoMassPlant

__all__ = ["Identification", "identify", "model_response", "measured_margins",
           "PARAMETERS", "PROMINENCE_DB"]

#: The identified parameters, in the order of :attr:`Identification.values`.
PARAMETERS = ("J_M", "J_L", "K_s", "c_s", "delay")
#: The dip and peak of the first mode must each stand out this much (dB) from ω|G| around them.
PROMINENCE_DB = 6.0
#: Starting values of c_s tried, as factors on the peak height's estimate.
_C_STARTS = (1.0, 0.2, 5.0)


def model_response(omega, J_M: float, J_L: float, K_s: float, c_s: float = 0.0,
                   delay: float = 0.0) -> np.ndarray:
    """The model's T_M -> ω_M at ``omega`` (rad/s): the plant's motor response times e^(-jωτ).

    Parameters
    ----------
    omega : array_like
        Frequencies (rad/s).
    J_M, J_L, K_s, c_s : float
        Inertias (kg m^2), stiffness (N m/rad), shaft damping (N m s/rad).
    delay : float, optional
        τ (s).

    Returns
    -------
    numpy.ndarray
        Complex (rad/s)/(N m).

    Examples
    --------
    At the anti-resonance ω_a = √(K_s/J_L) (eq. 4) the undamped response is 0:

    >>> float(abs(model_response([2.0], 1.0, 0.25, 1.0)[0]))
    0.0
    """
    s = 1j * np.asarray(omega, dtype=float)
    num, den = _num_den(J_M, J_L, K_s, c_s, s)
    return num / den * np.exp(-s * delay)


def _num_den(J_M, J_L, K_s, c_s, s):
    """N_L(s) and s D(s) of T_M -> ω_M (the module's G without its delay)."""
    J = J_M + J_L
    return (J_L * s + c_s) * s + K_s, s * ((J_M * J_L * s + c_s * J) * s + K_s * J)


def _log_model(x, s) -> np.ndarray:
    """ln G(s) with x = (ln J_M, ln J_L, ln K_s, c_s, τ)."""
    num, den = _num_den(*np.exp(x[:3]), x[3], s)
    return np.log(num) - np.log(den) - s * x[4]


def _residual(x, s, log_h, w) -> np.ndarray:
    e = _log_model(x, s) - log_h
    e = e.real + 1j * ((e.imag + math.pi) % (2 * math.pi) - math.pi)
    return np.concatenate([w * e.real, w * e.imag])


def _prominent(y, prominence):
    """Indices of the local maxima of y standing out by ``prominence``."""
    from scipy.signal import find_peaks

    return find_peaks(y, prominence=prominence)[0]


def _first_mode(fr: FrequencyResponse):
    """(i_a, i_r, end): indices of the first dip and the peak after it in ω|G| (dB), and the
    end of the fitted band; a MeasurementError without such a pair."""
    w = fr.omega
    y = 20 * np.log10(w * np.abs(fr.response))
    ok = np.ones(len(w), bool) if fr.coherence is None else fr.coherence >= 0.5
    idx = np.flatnonzero(ok)
    if idx.size < 5:
        raise MeasurementError("the coherence is below 0.5 at all but "
                               f"{idx.size} frequencies: nothing to fit")
    ys = y[idx]
    dips, peaks = _prominent(-ys, PROMINENCE_DB), _prominent(ys, PROMINENCE_DB)
    band = (f"between {w[0] / (2 * math.pi):.4g} and {w[-1] / (2 * math.pi):.4g} Hz")
    for d in dips:
        after = peaks[peaks > d]
        if after.size:
            i_a, i_r = idx[d], idx[after[0]]
            later = dips[dips > after[0]]
            end = len(w)
            if later.size:
                cut = math.sqrt(w[i_r] * w[idx[later[0]]])
                end = int(np.searchsorted(w, cut))
            return i_a, i_r, end
    raise MeasurementError("no resonance in the measured band: ω·|G| has no dip followed by "
                           f"a peak of at least {PROMINENCE_DB:g} dB {band}")


def _start(fr: FrequencyResponse, i_a: int, i_r: int, end: int) -> np.ndarray:
    """Starting parameters x0 from the peaks (the module's step 1)."""
    w, h = fr.omega[:end], fr.response[:end]
    wa, wr = w[i_a], w[i_r]
    R0 = max((wr / wa) ** 2 - 1.0, 1e-3)                            # eq. (5)
    low = w < 0.5 * wa
    low = low if low.sum() >= 3 else np.arange(len(w)) < 3
    J = float(np.median(1.0 / (w[low] * np.abs(h[low]))))          # |G| -> 1/(J ω)
    J_M = J / (1 + R0)
    J_L = J - J_M
    K_s = J_L * wa ** 2                                             # eq. (4)
    c_s = R0 * J_M * J_L / (J ** 2 * abs(h[i_r]))                   # derived in the docstring
    x = np.array([math.log(J_M), math.log(J_L), math.log(K_s), c_s, 0.0])
    # the delay: the slope of the phase the model leaves over, above the dip
    lag = np.unwrap(np.angle(h / np.exp(_log_model(x, 1j * w))))
    sel = w > wa
    if sel.sum() >= 3:
        slope = np.polyfit(w[sel], lag[sel], 1)[0]
        x[4] = max(-slope, 0.0)
    return x


@dataclass(frozen=True)
class Identification:
    """A plant identified from a measured frequency response.

    Attributes
    ----------
    plant : TwoMassPlant
        J_M, J_L, K_s and c_s (B_M = B_L = 0).
    delay : float
        τ (s); 0 when not fitted.
    ci : dict
        ``name -> (low, high)``: 95 % confidence interval of each of :data:`PARAMETERS`.
    nrmse_db : float
        20 log₁₀ √(Σ w² |G_model/G_measured - 1|² / Σ w²) over the fitted points (dB; w the
        coherence weights, 1 without coherence).
    measured : FrequencyResponse
        The measurement as read.
    fitted : numpy.ndarray
        The model's complex response at ``measured.omega`` (every point, fitted or not).
    used : numpy.ndarray
        Boolean mask of the points fitted (the first mode's band).
    """

    plant: TwoMassPlant
    delay: float
    ci: dict
    nrmse_db: float
    measured: FrequencyResponse
    fitted: np.ndarray = field(repr=False)
    used: np.ndarray = field(repr=False)

    @property
    def values(self) -> dict:
        """``name -> value`` of :data:`PARAMETERS`."""
        p = self.plant
        return {"J_M": p.J_M, "J_L": p.J_L, "K_s": p.K_s, "c_s": p.c_s, "delay": self.delay}

    @property
    def band(self) -> tuple[float, float]:
        """Lowest and highest fitted frequency (rad/s)."""
        w = self.measured.omega[self.used]
        return float(w[0]), float(w[-1])

    def fitted_frd(self):
        """The fitted model at the measured frequencies.

        Returns
        -------
        control.FrequencyResponseData
            Frequencies in rad/s.
        """
        import control

        return control.frd(self.fitted, self.measured.omega)

    def scenario_fields(self) -> dict:
        """The :class:`twomass.Scenario` fields of this plant.

        Returns
        -------
        dict
            ``J_total``, ``K_s``, ``inertia_ratio`` (R0 = J_L/J_M, eq. 5) and
            ``shaft_damping``.
        """
        p = self.plant
        return {"J_total": p.J_total, "K_s": p.K_s, "inertia_ratio": p.inertia_ratio,
                "shaft_damping": p.c_s}

    def to_dict(self) -> dict:
        """What ``twomass identify --json`` prints.

        Returns
        -------
        dict
            The parameters, ``ci`` (name -> [low, high]), ``nrmse_db``, ``omega_a`` and
            ``omega_r`` (rad/s), ``band_hz`` (the fitted band) and ``points`` (fitted).
        """
        out = {k: float(v) for k, v in self.values.items()}
        out["ci"] = {k: [float(lo), float(hi)] for k, (lo, hi) in self.ci.items()}
        out["nrmse_db"] = float(self.nrmse_db)
        out["omega_a"], out["omega_r"] = self.plant.omega_a, self.plant.omega_r
        lo, hi = self.band
        out["band_hz"] = [lo / (2 * math.pi), hi / (2 * math.pi)]
        out["points"] = int(self.used.sum())
        return out


def identify(source, *, delay: bool = True, band=None) -> Identification:
    """Identify J_M, J_L, K_s, c_s (and a delay) from a measured T_M -> ω_M.

    Parameters
    ----------
    source : FrequencyResponse, tuple, str, os.PathLike, bytes or mapping
        A measurement; arrays ``(omega, response)`` or ``(omega, response, coherence)``
        (rad/s, complex (rad/s)/(N m), γ²); or anything
        :func:`twomass.measurement.read_measurement` reads (a frequency-response or
        time-trace CSV, or its columns as arrays).
    delay : bool, optional
        Fit a pure delay τ (default); False fixes τ = 0.
    band : (float, float), optional
        Fit only between these frequencies (Hz); default the first mode's band (the module's
        step 2).

    Returns
    -------
    Identification

    Raises
    ------
    MeasurementError
        A file or arrays that cannot be read, or a response without a resonance in its band.

    Examples
    --------
    A noise-free response of a known plant is identified to round-off:

    >>> import numpy as np
    >>> w = np.logspace(-1, 1, 200) * 2.0            # 0.1 - 10 ω_r; ω_r = 2 rad/s
    >>> g = model_response(w, 0.5, 0.5, 1.0, 0.02)
    >>> fit = identify({"frequency_rad_s": w, "magnitude_abs": abs(g),
    ...                 "phase_rad": np.angle(g)}, delay=False)
    >>> [round(v, 9) for v in (fit.plant.J_M, fit.plant.J_L, fit.plant.K_s, fit.plant.c_s)]
    [0.5, 0.5, 1.0, 0.02]
    """
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    if isinstance(source, tuple) and len(source) in (2, 3):
        source = FrequencyResponse(*source)
    fr = source if isinstance(source, FrequencyResponse) else read_measurement(source)
    i_a, i_r, end = _first_mode(fr)
    used = np.arange(len(fr)) < end
    if band is not None:
        lo, hi = (2 * math.pi * float(b) for b in band)
        if not (0 < lo < hi):
            raise MeasurementError(f"band must be two increasing frequencies > 0 (Hz), "
                                   f"got {band!r}")
        used = (fr.omega >= lo) & (fr.omega <= hi)
        if not fr.omega[used][0] < fr.omega[i_a] < fr.omega[i_r] < fr.omega[used][-1]:
            raise MeasurementError("band must hold the first mode's dip and peak "
                                   f"({fr.omega[i_a] / (2 * math.pi):.4g} and "
                                   f"{fr.omega[i_r] / (2 * math.pi):.4g} Hz)")
    n_used = int(used.sum())
    n_par = 5 if delay else 4
    if 2 * n_used <= n_par + 2:
        raise MeasurementError(f"{n_used} points in the fitted band: too few")
    s = 1j * fr.omega[used]
    log_h = np.log(fr.response[used])
    wts = fr.weights[used]
    x0 = _start(fr, i_a, i_r, end)
    if not delay:
        x0[4] = 0.0
    free = slice(0, n_par)

    def fun(xf):
        x = np.concatenate([xf, x0[n_par:]])
        return _residual(x, s, log_h, wts)

    lower = np.array([-np.inf, -np.inf, -np.inf, 0.0, 0.0])[free]
    scale = np.array([1.0, 1.0, 1.0, max(x0[3], 1e-12), max(x0[4], 1e-3 / fr.omega[-1])])[free]
    best = None
    for k in _C_STARTS:
        start = x0.copy()
        start[3] *= k
        sol = least_squares(fun, start[free], bounds=(lower, np.inf), x_scale=scale,
                            method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=400)
        if best is None or sol.cost < best.cost:
            best = sol
    x = np.concatenate([best.x, x0[n_par:]])
    if x[4] < 1e-9 / fr.omega[-1]:       # at its bound: a delay below round-off is none
        x[4] = 0.0
    m = 2 * n_used
    dof = m - n_par
    s2 = 2.0 * best.cost / dof
    Jac = best.jac
    cov = s2 * np.linalg.pinv(Jac.T @ Jac)
    half = student_t.ppf(0.975, dof) * np.sqrt(np.clip(np.diag(cov), 0.0, None))
    ci = {}
    for k, name in enumerate(PARAMETERS):
        if k >= n_par:
            ci[name] = (0.0, 0.0)
        elif k < 3:
            ci[name] = (math.exp(x[k] - half[k]), math.exp(x[k] + half[k]))
        else:
            ci[name] = (max(float(x[k] - half[k]), 0.0), float(x[k] + half[k]))
    J_M, J_L, K_s = np.exp(x[:3])
    plant = TwoMassPlant(float(J_M), float(J_L), float(K_s), c_s=float(x[3]))
    fitted = np.exp(_log_model(x, 1j * fr.omega))
    rel = fitted[used] / fr.response[used] - 1.0
    w2 = wts ** 2
    nrmse = 20 * math.log10(max(math.sqrt(float(np.sum(w2 * np.abs(rel) ** 2) / np.sum(w2))),
                                1e-300))
    return Identification(plant, float(x[4]), ci, nrmse, fr, fitted, used)


def _crossings(w, y):
    """Frequencies where y (sampled at w) crosses 0, interpolated linearly in ln ω."""
    y = np.asarray(y, dtype=float)
    k = np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)
    lw = np.log(w)
    frac = y[k] / (y[k] - y[k + 1])
    return np.exp(lw[k] + frac * (lw[k + 1] - lw[k]))


def _interpolated(w, L):
    """L at any ω within w: ln|L| and the unwrapped phase interpolated linearly in ln ω."""
    lw, mag, ph = np.log(w), np.log(np.abs(L)), np.unwrap(np.angle(L))

    def at(x):
        lx = np.log(np.asarray(x, dtype=float))
        return np.exp(np.interp(lx, lw, mag) + 1j * np.interp(lx, lw, ph))
    return at


def measured_margins(loop, measured: FrequencyResponse):
    """The open-loop margins of a loop's controller on a measured plant response.

    Parameters
    ----------
    loop : ClosedLoop
        A continuous loop (:class:`twomass.ClosedLoop`): its controller and observer.
    measured : FrequencyResponse
        The plant's measured T_M -> ω_M, which replaces the loop's plant.

    Returns
    -------
    Margins
        From the crossings of |L| = 1 and ∠L = -180° on the measured grid (interpolated in
        ln ω), with L = :meth:`ClosedLoop.open_loop_on` (measured); ``inf`` where the measured
        band holds no crossing.
    """
    from .loops import margins_at

    w = measured.omega
    L = loop.open_loop_on(w, measured.response)
    gain = _crossings(w, np.log(np.abs(L)))
    phase = np.unwrap(np.angle(L))
    # ∠L = -180° (mod 360°): crossings of sin(∠L) = Im L/|L| with Re L < 0
    k = np.arange(math.floor((phase.min() + math.pi) / (2 * math.pi)) - 1,
                  math.ceil((phase.max() + math.pi) / (2 * math.pi)) + 1)
    pc = np.concatenate([_crossings(w, phase - (-math.pi + 2 * math.pi * n)) for n in k]) \
        if len(w) > 1 else np.empty(0)
    at = _interpolated(w, L)
    return margins_at((np.sort(gain), np.sort(pc)), at)
