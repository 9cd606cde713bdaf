"""Linear closed loops: a nominal design applied to a real plant.

One loop builder serves every observer. With the real plant written as
(Fig. 4; :meth:`TwoMassPlant.side_polynomials`, shaft damping c_s and frictions B_M, B_L
included, all 0 in the paper)::

    ω_M = (N_L T_M - C T_L) / D_p,   ω_L = (C ω_M - s T_L) / N_L
    N_L = J_L s^2 + (B_L + c_s) s + K_s,   C = c_s s + K_s,   M = J_M s^2 + (B_M + c_s) s + K_s
    D_p = (M N_L - C^2) / s              (lossless: N_L = J_L s^2 + K_s, C = K_s,
                                          D_p = s (J_M J_L s^2 + K_s (J_M + J_L)))

the observer as ``T_M = (num_u u - num_w ω_M) / F``
(:meth:`DisturbanceObserver.polynomials`) and the PI controller with the
set-point weight β of its proportional term as
``u = (β Kp s + KI)/s · ω_ref - (Kp s + KI)/s · ω_M`` (β = 1: PI,
u = Kp (ω_ref - ω_M) + KI ∫(ω_ref - ω_M); β = 0: I-P, CDM's pre-filter,
u = KI ∫(ω_ref - ω_M) - Kp ω_M), elimination gives::

    Q   = D_p F + num_w N_L                  plant seen by the PI: num_u N_L / Q  (eq. 28)
    Φ   = Q s + num_u N_L (Kp s + KI)        characteristic polynomial (eqs. 15, 30)
    ω_ref -> ω_M :  num_u N_L (β Kp s + KI) / Φ
    ω_ref -> ω_L :  C num_u (β Kp s + KI) / Φ
    T_L   -> ω_M : -C F s / Φ
    T_L   -> ω_L : -[F s M + num_w s^2 + num_u s (Kp s + KI)] / Φ

(the last uses s D_p + C^2 = M N_L). Frequency responses are
these polynomials evaluated with numpy on s = jω; :meth:`ClosedLoop.tf` gives
the same loops as python-control objects.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import cdm
from .observer import DisturbanceObserver
from .plant import TwoMassPlant

__all__ = ["ClosedLoop", "Margins", "closed_loop", "design_observer", "margins_at", "LOOP_NAMES",
           "REFERENCE_PATHS", "SETPOINT_WEIGHT", "setpoint_weight"]

#: Transfer functions every :class:`ClosedLoop` provides.
LOOP_NAMES = ("ref_to_omega_M", "ref_to_omega_L", "load_to_omega_M", "load_to_omega_L",
              "plant_observed", "plant_bare", "open_loop")

#: Reference path -> set-point weight β of the proportional term (derived: 1 = PI, 0 = I-P).
SETPOINT_WEIGHT = {"pi": 1.0, "ip": 0.0}

#: How the speed reference may enter the controller.
REFERENCE_PATHS = tuple(SETPOINT_WEIGHT)


def setpoint_weight(reference_path: str) -> float:
    """The set-point weight β of a reference path.

    Parameters
    ----------
    reference_path : {"pi", "ip"}
        "pi": u = Kp (ω_ref - ω_M) + KI ∫e; "ip": u = KI ∫e - Kp ω_M.

    Returns
    -------
    float
        β in u = Kp (β ω_ref - ω_M) + KI ∫(ω_ref - ω_M).
    """
    if not isinstance(reference_path, str) or reference_path not in SETPOINT_WEIGHT:
        raise ValueError(f"reference_path must be one of {REFERENCE_PATHS}, got {reference_path!r}")
    return SETPOINT_WEIGHT[reference_path]


def _add(*polys) -> np.ndarray:
    n = max(len(p) for p in polys)
    out = np.zeros(n)
    for p in polys:
        out[n - len(p):] += p
    return out


def _mul(*polys) -> np.ndarray:
    out = np.array([1.0])
    for p in polys:
        out = np.convolve(out, p)
    return out


def _trim(p: np.ndarray) -> np.ndarray:
    nz = np.flatnonzero(p)
    return p[nz[0]:] if nz.size else np.array([0.0])


@dataclass(frozen=True)
class Margins:
    """Stability margins of the open speed loop.

    Attributes
    ----------
    gain_margin : float
        Smallest gain margin (ratio, not dB); ``inf`` when the phase never
        crosses -180°.
    phase_margin : float
        Phase margin at the gain crossover with the smallest |margin| (deg);
        ``inf`` without gain crossover.
    omega_gain : float
        Phase crossover frequency of ``gain_margin`` (rad/s), ``nan`` if none.
    omega_phase : float
        Gain crossover frequency of ``phase_margin`` (rad/s), ``nan`` if none.
    """

    gain_margin: float
    phase_margin: float
    omega_gain: float
    omega_phase: float


def _reflect(p: np.ndarray) -> np.ndarray:
    """Coefficients of p(-s)."""
    n = len(p) - 1
    return p * (-1.0) ** (n - np.arange(n + 1))


def _on_jw(p: np.ndarray) -> np.ndarray:
    """Real coefficients in ω of an even polynomial q(s) evaluated at s = jω."""
    n = len(p) - 1
    powers = n - np.arange(n + 1)
    out = p * np.real(1j ** powers)
    return _trim(out)


def _positive_real_roots(p: np.ndarray) -> np.ndarray:
    p = _trim(p)
    if len(p) < 2:
        return np.empty(0)
    r = np.roots(p)
    scale = max(1.0, float(np.max(np.abs(r)))) if r.size else 1.0
    r = r[(np.abs(r.imag) <= 1e-7 * scale) & (r.real > 1e-9 * scale)].real
    return np.unique(r)


@dataclass(frozen=True)
class ClosedLoop:
    """PI speed loop with a disturbance observer on a (real) two-mass plant.

    Parameters
    ----------
    plant : TwoMassPlant
        The real plant (nominal × (1 + error)).
    Kp, KI : float
        PI gains (plant units).
    observer : DisturbanceObserver
        The observer as designed on the nominal plant.
    reference_path : {"pi", "ip"}, optional
        "pi" (default): u = Kp (ω_ref - ω_M) + KI ∫(ω_ref - ω_M); "ip" (I-P):
        u = KI ∫(ω_ref - ω_M) - Kp ω_M. Changes only the ``ref_to_*`` numerators.
    notch : NotchFilter, optional
        A notch N(s) on the torque reference (:mod:`twomass.notch`): the observer's
        polynomials become (N_n num_u, N_n num_w, N_d F).

    Attributes
    ----------
    polynomials : dict
        ``name -> (num, den)`` for every name in :data:`LOOP_NAMES`,
        highest power first.
    characteristic_polynomial : numpy.ndarray
        Φ(s), whose roots are the closed-loop poles.
    """

    plant: TwoMassPlant
    Kp: float
    KI: float
    observer: DisturbanceObserver
    reference_path: str = "pi"
    notch: object = None
    polynomials: dict = field(init=False, repr=False, compare=False)
    characteristic_polynomial: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        P = self.plant
        num_u, num_w, F = self._controller_polynomials()
        M, N_L, C = P.side_polynomials()
        _, D_p = P.motor_polynomials()
        Nc, s = np.array([self.Kp, self.KI]), np.array([1.0, 0.0])
        beta = setpoint_weight(self.reference_path)
        Nr = np.array([beta * self.Kp, self.KI])                 # derived: β Kp s + KI (ω_ref)
        Q = _add(_mul(D_p, F), _mul(num_w, N_L))                 # eq. (28) denominator
        Phi = _trim(_add(_mul(Q, s), _mul(num_u, N_L, Nc)))     # eqs. (15), (30)
        load_motor = _add(_mul(M, F, s), _mul(num_w, s, s), _mul(num_u, s, Nc))
        polys = {
            "ref_to_omega_M": (_mul(num_u, N_L, Nr), Phi),
            "ref_to_omega_L": (_mul(C, num_u, Nr), Phi),
            "load_to_omega_M": (-_mul(C, F, s), Phi),
            "load_to_omega_L": (-load_motor, Phi),
            "plant_observed": (_mul(num_u, N_L), _trim(Q)),
            "plant_bare": (N_L, D_p),
            "open_loop": (_mul(num_u, N_L, Nc), _trim(_mul(Q, s))),
        }
        object.__setattr__(self, "polynomials", {k: (_trim(n), d) for k, (n, d) in polys.items()})
        object.__setattr__(self, "characteristic_polynomial", Phi)

    def _controller_polynomials(self):
        """(num_u, num_w, F) of ``T_M = (num_u u - num_w ω_M) / F``, the notch included."""
        num_u, num_w, F = self.observer.polynomials()
        if self.notch is not None:
            # a notch N = N_n / N_d on the torque reference: T_M = N (num_u u - num_w ω_M) / F
            N_n, N_d = self.notch.polynomials()
            num_u, num_w, F = _mul(num_u, N_n), _mul(num_w, N_n), _mul(F, N_d)
        return num_u, num_w, F

    def open_loop_on(self, omega, plant_response) -> np.ndarray:
        """The open speed loop with the plant replaced by a (measured) frequency response.

        Parameters
        ----------
        omega : array_like
            Frequencies (rad/s).
        plant_response : array_like
            The plant's complex T_M -> ω_M, P(jω), at ``omega``.

        Returns
        -------
        numpy.ndarray
            L(jω) = num_u (Kp s + KI) P / (s (F + num_w P)) at s = jω: "open_loop" of
            :attr:`polynomials` with N_L/D_p replaced by P (the observer's loop closed on P).
        """
        s = 1j * np.asarray(omega, dtype=float)
        P = np.asarray(plant_response, dtype=complex)
        num_u, num_w, F = (np.polyval(p, s) for p in self._controller_polynomials())
        with np.errstate(divide="ignore", invalid="ignore"):
            return num_u * (self.Kp * s + self.KI) * P / (s * (F + num_w * P))

    @property
    def sample_time(self) -> float:
        """Controller sample time (s): 0, the controller is continuous.

        The interface shared with :class:`twomass.sampled.SampledLoop` (whose
        ``sample_time`` is T > 0), as scipy's ``dt`` and python-control's ``isdtime``.
        """
        return 0.0

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles (rad/s), the roots of Φ, sorted by real part."""
        p = np.roots(self.characteristic_polynomial)
        return p[np.argsort(p.real)]

    @property
    def stable(self) -> bool:
        """True when every closed-loop pole has a negative real part."""
        return bool(np.all(self.poles.real < 0.0))

    @property
    def gamma(self) -> np.ndarray:
        """Stability indices of Φ (nan where a coefficient is not positive)."""
        a = self.characteristic_polynomial[::-1]  # a_0 first, so the result is γ_1 .. γ_{n-1}
        with np.errstate(all="ignore"):
            g = a[1:-1] ** 2 / (a[:-2] * a[2:])
        return np.where((a[1:-1] > 0) & (a[:-2] > 0) & (a[2:] > 0), g, np.nan)

    @property
    def tau(self) -> float:
        """Equivalent time constant a_1/a_0 of Φ (s)."""
        return cdm.equivalent_time_constant(self.characteristic_polynomial)

    def tf(self, name: str):
        """One loop as a python-control transfer function.

        Parameters
        ----------
        name : str
            One of :data:`LOOP_NAMES`.

        Returns
        -------
        control.TransferFunction
        """
        import control

        num, den = self._get(name)
        return control.tf(num, den)

    def _get(self, name):
        try:
            return self.polynomials[name]
        except KeyError:
            raise ValueError(f"unknown loop {name!r}; expected one of {LOOP_NAMES}") from None

    def frequency_response(self, omega, names=LOOP_NAMES) -> dict:
        """Complex frequency responses, evaluated directly on s = jω.

        Parameters
        ----------
        omega : array_like
            Frequencies (rad/s).
        names : sequence of str, optional
            Which loops (default all of :data:`LOOP_NAMES`).

        Returns
        -------
        dict
            ``name -> complex ndarray`` of the same shape as ``omega``.
        """
        s = 1j * np.asarray(omega, dtype=float)
        out = {}
        with np.errstate(divide="ignore", invalid="ignore"):
            for name in names:
                num, den = self._get(name)
                out[name] = np.polyval(num, s) / np.polyval(den, s)
        return out

    def crossovers(self) -> tuple[np.ndarray, np.ndarray]:
        """Gain and phase crossover frequencies of the open speed loop, from polynomial roots.

        Returns
        -------
        gain, phase : numpy.ndarray
            Increasing frequencies (rad/s) > 0: the gain crossovers are the positive real roots
            of |N(jω)|^2 - |D(jω)|^2 (|L| = 1), the phase crossovers those of Im N(jω) D(-jω)
            where L(jω) is finite, non-zero and Re L < 0 (L = -|L|: on the -180° line).
        """
        N, D = self.polynomials["open_loop"]
        NN, DD = _mul(N, _reflect(N)), _mul(D, _reflect(D))
        w_gc = _positive_real_roots(_on_jw(_add(NN, -DD)))
        cross = _mul(N, _reflect(D))        # N(jω) D(-jω) = L(jω) |D(jω)|^2
        n = len(cross) - 1
        imag = _trim(cross * np.real(1j ** (n - np.arange(n + 1) - 1)))
        w_pc = _positive_real_roots(imag)
        if w_pc.size:
            Nv, Dv = np.polyval(N, 1j * w_pc), np.polyval(D, 1j * w_pc)
            scale = np.sqrt(np.abs(Nv) ** 2 + np.abs(Dv) ** 2)
            ok = (np.abs(Dv) > 1e-9 * scale) & (np.abs(Nv) > 1e-9 * scale)  # not a pole or zero of L
            w_pc = w_pc[ok][(Nv[ok] / Dv[ok]).real < 0]
        return w_gc, w_pc

    def margins(self) -> Margins:
        """Gain and phase margins of the open speed loop, from polynomial roots.

        Returns
        -------
        Margins
            Computed exactly at the crossovers of :meth:`crossovers`. For the whole range
            of loop gain that keeps the loop stable (both margins of a conditionally stable
            loop) see :func:`twomass.stability.loop_stability`.
        """
        return margins_at(self.crossovers(), self._open_loop_at)

    def _open_loop_at(self, w):
        N, D = self.polynomials["open_loop"]
        return np.polyval(N, 1j * w) / np.polyval(D, 1j * w)

    @property
    def open_loop_poles(self) -> np.ndarray:
        """Poles of the open speed loop L (rad/s), sorted by real part (the PI's and the
        plant's integrators are at 0)."""
        p = np.roots(self.polynomials["open_loop"][1])
        return p[np.argsort(p.real, kind="stable")]

    def poles_with_gain(self, k: float) -> np.ndarray:
        """Closed-loop poles with the open loop scaled by a gain factor.

        Parameters
        ----------
        k : float
            Factor on the open loop L = N/D (1: the loop as designed).

        Returns
        -------
        numpy.ndarray
            The roots of D + k N (rad/s), sorted by real part; ``k = 1`` gives :attr:`poles`.
        """
        N, D = self.polynomials["open_loop"]
        p = np.roots(_add(D, k * N))
        return p[np.argsort(p.real, kind="stable")]


def margins_at(crossovers, L) -> Margins:
    """The margins closest to instability at given crossovers of an open loop.

    Shared by the continuous and the sampled loop (:meth:`ClosedLoop.margins`,
    :meth:`twomass.sampled.SampledLoop.margins`).

    Parameters
    ----------
    crossovers : (array_like, array_like)
        Gain crossovers (|L| = 1) and phase crossovers (L real, negative), rad/s.
    L : callable
        ``L(omega_array)``: the open loop's complex response there.

    Returns
    -------
    Margins
        The phase margin with the smallest |value| and the gain margin closest to 1 on a
        log scale.
    """
    w_gc, w_pc = crossovers
    pm, w_pm = math.inf, math.nan
    if len(w_gc):
        margins = np.degrees(np.angle(L(np.asarray(w_gc)))) + 180.0
        margins = (margins + 180.0) % 360.0 - 180.0
        k = int(np.argmin(np.abs(margins)))
        pm, w_pm = float(margins[k]), float(w_gc[k])
    gm, w_gm = math.inf, math.nan
    if len(w_pc):
        gms = 1.0 / np.abs(L(np.asarray(w_pc)))
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, w_gm = float(gms[k]), float(w_pc[k])
    return Margins(gm, pm, w_gm, w_pm)


def design_observer(design, fast_cutoff_ratio: float = 20.0) -> DisturbanceObserver:
    """The observer of a design as it runs on a plant.

    Parameters
    ----------
    design : FastDesign, SlowDesign or PIDesign
        The design.
    fast_cutoff_ratio : float, optional
        The fast observer's cut-off is ``fast_cutoff_ratio * omega_r`` of the
        nominal plant (eq. 3); ``inf`` gives the ideal observer (eq. 15).
        Ignored for the other designs.

    Returns
    -------
    DisturbanceObserver
    """
    from .design import FastDesign

    if isinstance(design, FastDesign):
        if not fast_cutoff_ratio > 0:
            raise ValueError(f"fast_cutoff_ratio must be positive, got {fast_cutoff_ratio!r}")
        return design.observer(fast_cutoff_ratio * design.plant.omega_r)
    return design.observer()


def closed_loop(design, plant: TwoMassPlant | None = None, *,
                fast_cutoff_ratio: float = 20.0, reference_path: str = "pi") -> ClosedLoop:
    """Apply a nominal design to a real plant.

    Parameters
    ----------
    design : FastDesign, SlowDesign, PIDesign or NotchDesign
        The design (carries its nominal plant; a NotchDesign its notch).
    plant : TwoMassPlant, optional
        The real plant; the nominal one by default.
    fast_cutoff_ratio : float, optional
        The fast observer's cut-off is ``fast_cutoff_ratio * omega_r`` of the
        nominal plant (eq. 3); ``inf`` gives the ideal observer (eq. 15).
        Ignored for the other designs.
    reference_path : {"pi", "ip"}, optional
        How the reference enters the controller (see :class:`ClosedLoop`).

    Returns
    -------
    ClosedLoop
    """
    return ClosedLoop(design.plant if plant is None else plant, design.Kp, design.KI,
                      design_observer(design, fast_cutoff_ratio), reference_path,
                      getattr(design, "notch", None))
