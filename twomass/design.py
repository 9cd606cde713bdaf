"""Manabe-polynomial designs of the PI speed loop for both observers.

All three designs share one result shape: PI gains ``Kp``, ``KI`` in the
plant's units (torque per speed, torque per angle) and the observer that goes
with them (:class:`~twomass.observer.DisturbanceObserver`).

Fast observer (resonance ratio control), normalized with J_L = 1, ω_a = 1
--------------------------------------------------------------------------
Eq. (15)::

    P(s) = q s^4 + Kp(1-q) s^3 + {1 + KI(1-q)} s^2 + Kp(1-q) s + KI(1-q)

With x = Kp(1-q), y = KI(1-q) the conditions γ_2: a_2 = sqrt(γ_2) a_3 and the
symmetry a_3 = a_1 give, for any targets (γ_1, γ_2, γ_3),

    τ = γ_1 sqrt(γ_2),  y = 1 / (γ_1 γ_2 - 1),  q = γ_1 y / γ_3,  x = τ y

which for Manabe's (2.5, 2, 2) is eqs. (20)-(23): q = 5/16, τ = 5√2/2,
Kp = 10√2/11, KI = 4/11. Real units: eqs. (24)-(26).

Fixed resonance ratio (derived here): γ_1 and γ_2 alone fix y and x (and τ),
independently of q, so a given H (q = 1/H^2, eqs. 11, 12) leaves

    Kp = x / (1-q),  KI = y / (1-q),  γ_3 = x^2 / (q (1+y)) = (1+y) / (γ_2 q)

e.g. Yuki's H = √5 with Manabe's γ_1, γ_2: γ_3 = (5/4) / (2/5) = 3.125, against
Hori's optimum H = 0.8√5 (γ_3 = 2).

Slow observer, normalized with ω_a = 1 and J_M0 + J_L = 1 (so J_M0 = 1/p)
--------------------------------------------------------------------------
Eq. (30), corrected (the a_2 term reads "r ω" in print; it is r ω_o)::

    a_5 = 1,            a_4 = Kp p + r ω_o,
    a_3 = Kp p (ω_o + ω_c) + p,   a_2 = Kp p (ω_o ω_c + 1) + r ω_o,
    a_1 = Kp p (ω_o + ω_c),       a_0 = Kp p ω_o ω_c

Dividing a_0 .. a_4 by p gives b_i with b_3 = 1 + b_1 and b_2 = b_4 + b_0 for
*every* r. Imposing a standard form b_i = b_0 τ^i / (γ_1^{i-1} ...) on these two
identities fixes τ and b_0 alone (eq. 36: τ^4 - 50 τ^2 + 125 = 0 for Manabe's
indices, τ = sqrt(25 + 10√5)); with A = b_4 / b_0 (eq. 40, = 9 + 4√5) and
B = 1 / b_0 (eq. 41) the remaining conditions reduce to the cubic

    ρ B ω_o^3 - A ω_o^2 + τ ω_o - 1 = 0,   ρ = r / p     (eq. 39 for ρ = 1)

and Kp = A/B - ρ ω_o (eq. 42), ω_c = 1/(B Kp ω_o) (eq. 43). Hence τ and
γ_4 = p A^2 / (B (τ + B)) (eq. 37) do not depend on r; the printed constant
0.6973 in eq. (37) is a misprint of 0.6434 (see docs/errata.md).

Real units (derived here; the paper only says "multiply by ω_a"): with
σ = s/ω_a the real loop equals the normalized one when

    ω_o = ω_o,n ω_a,   ω_c = ω_c,n ω_a,   Kp = Kp,n J_total ω_a,   KI = Kp ω_c

because T_M' -> ω_M scales as 1 / (J_total ω_a) (J_M0 p = J_total).

Plain PI baseline
-----------------
Designed on the rigid body J_total s with γ_1 (2.5 by default) and, unless
given, the fast design's τ so the two are compared at equal speed:
Kp = γ_1 J_total / τ, KI = Kp / τ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from . import cdm
from ._validate import check_finite, check_positive
from .observer import DisturbanceObserver
from .plant import TwoMassPlant

__all__ = ["FastDesign", "SlowDesign", "PIDesign", "design_fast", "design_slow", "design_pi",
           "fast_polynomial", "slow_polynomial", "slow_constants"]

_STANDARD3 = cdm.manabe_indices(4)  # (2.5, 2, 2)


def _indices(indices, n: int) -> tuple[float, ...]:
    if indices is None:
        return _STANDARD3[:n]
    g = tuple(float(v) for v in indices)
    if len(g) != n or not all(math.isfinite(v) and v > 0 for v in g):
        raise ValueError(f"indices must be {n} positive finite numbers, got {indices!r}")
    return g


def fast_polynomial(q: float, Kp: float, KI: float) -> np.ndarray:
    """Normalized closed-loop polynomial of the fast design (eq. 15).

    Parameters
    ----------
    q : float
        1 / H^2 (eq. 12).
    Kp, KI : float
        Normalized PI gains (J_L = 1, ω_a = 1).

    Returns
    -------
    numpy.ndarray
        ``[a_4, a_3, a_2, a_1, a_0]``.
    """
    x, y = Kp * (1.0 - q), KI * (1.0 - q)
    return np.array([q, x, 1.0 + y, x, y])  # eq. (15)


def slow_polynomial(p: float, r: float, omega_o: float, omega_c: float, Kp: float) -> np.ndarray:
    """Normalized closed-loop polynomial of the slow design (eq. 30, corrected).

    Parameters
    ----------
    p : float
        1 + R0 (eq. 27).
    r : float
        Observer inertia / J_M0.
    omega_o, omega_c, Kp : float
        Normalized observer cut-off, PI corner and gain (ω_a = 1, J_total = 1).

    Returns
    -------
    numpy.ndarray
        ``[a_5, ..., a_0]``.
    """
    k = Kp * p
    return np.array([1.0, k + r * omega_o, k * (omega_o + omega_c) + p,  # eq. (30)
                     k * (omega_o * omega_c + 1.0) + r * omega_o,
                     k * (omega_o + omega_c), k * omega_o * omega_c])


@dataclass(frozen=True)
class _Design:
    plant: TwoMassPlant
    Kp: float
    KI: float
    tau: float
    indices: tuple
    gamma: tuple
    poles: np.ndarray = field(repr=False, compare=False)

    def characteristic_polynomial(self) -> np.ndarray:
        """Nominal closed-loop characteristic polynomial in real units.

        Returns
        -------
        numpy.ndarray
            Monic coefficients, highest power first, whose roots are ``poles``.
        """
        return np.real(np.poly(self.poles))


@dataclass(frozen=True)
class FastDesign(_Design):
    """Resonance ratio control with the fast observer (eqs. 6-26).

    Attributes
    ----------
    plant : TwoMassPlant
        The nominal plant designed for.
    K : float
        Input gain; (1 - K) d̂ is fed back (eq. 9).
    H, R, q : float
        Resonance ratio, virtual inertia ratio J_L/J_M and 1/H^2 (eqs. 11-13).
    Kp, KI : float
        PI gains in plant units (eqs. 25, 26).
    tau : float
        Equivalent time constant (s, eq. 24).
    Kp_n, KI_n, tau_n : float
        Normalized values (eqs. 21-23).
    indices : tuple
        Target (γ_1, γ_2, γ_3); γ_3 is not imposed when H was given.
    gamma : tuple
        Achieved (γ_1, γ_2, γ_3) of eq. (15).
    poles : numpy.ndarray
        Nominal closed-loop poles with the ideal observer (rad/s).
    """

    K: float = 1.0
    H: float = 1.0
    R: float = 0.0
    q: float = 1.0
    Kp_n: float = 0.0
    KI_n: float = 0.0
    tau_n: float = 0.0

    def observer(self, omega_o: float = math.inf) -> DisturbanceObserver:
        """The fast observer for this design.

        Parameters
        ----------
        omega_o : float, optional
            Cut-off (rad/s); ``inf`` (default) is the paper's ideal observer.

        Returns
        -------
        DisturbanceObserver
            a = K, b = 1 - K, J_n = J_M0.
        """
        return DisturbanceObserver(self.K, 1.0 - self.K, self.plant.J_M, omega_o)


@dataclass(frozen=True)
class SlowDesign(_Design):
    """Slow disturbance observer with full compensation (eqs. 27-43).

    Attributes
    ----------
    plant : TwoMassPlant
        The nominal plant designed for.
    r : float
        Observer inertia / J_M0 (default p, eq. 38).
    p : float
        1 + R0 (eq. 27).
    omega_o, omega_c : float
        Observer cut-off and PI corner frequency (rad/s).
    Kp, KI : float
        PI gains in plant units; KI = Kp ω_c (eq. 29).
    tau : float
        Equivalent time constant (s), eq. (36) / ω_a.
    omega_o_n, omega_c_n, Kp_n, tau_n : float
        Normalized values (ω_a = 1, J_total = 1).
    indices : tuple
        Target (γ_1, γ_2, γ_3).
    gamma : tuple
        Achieved (γ_1, γ_2, γ_3, γ_4) of eq. (30); γ_4 ∝ p (eq. 37).
    poles : numpy.ndarray
        Nominal closed-loop poles (rad/s).
    """

    r: float = 1.0
    p: float = 1.0
    omega_o: float = 0.0
    omega_c: float = 0.0
    omega_o_n: float = 0.0
    omega_c_n: float = 0.0
    Kp_n: float = 0.0
    tau_n: float = 0.0

    def observer(self) -> DisturbanceObserver:
        """The slow observer for this design.

        Returns
        -------
        DisturbanceObserver
            a = 1, b = 1, J_n = r J_M0, cut-off ``omega_o``.
        """
        return DisturbanceObserver(1.0, 1.0, self.r * self.plant.J_M, self.omega_o)


@dataclass(frozen=True)
class PIDesign(_Design):
    """Plain PI speed control on the rigid total inertia (no observer).

    Attributes
    ----------
    plant : TwoMassPlant
        The nominal plant designed for.
    Kp, KI : float
        PI gains in plant units.
    tau : float
        Equivalent time constant Kp/KI (s).
    indices, gamma : tuple
        Target and achieved γ_1 of J_total s^2 + Kp s + KI.
    poles : numpy.ndarray
        Closed-loop poles of the rigid-body model (rad/s).
    """

    def observer(self) -> DisturbanceObserver:
        """The (absent) observer: a = 1, b = 0.

        Returns
        -------
        DisturbanceObserver
            T_M = u.
        """
        return DisturbanceObserver(1.0, 0.0, self.plant.J_M, math.inf)


def _fast_normalized_closed(g, q=None):
    """q, Kp_n, KI_n of eq. (15) for targets g; a given q fixes γ_3 instead of g[2]."""
    tau = g[0] * math.sqrt(g[1])                        # eq. (21), generalized
    y = 1.0 / (g[0] * g[1] - 1.0)                       # derived: γ_1 γ_2 = (1+y)/y
    if q is None:
        q = g[0] * y / g[2]                             # derived: γ_3 = x^2/(q(1+y)), x = τ y
    return q, tau * y / (1.0 - q), y / (1.0 - q)        # eqs. (22), (23), generalized


def _check_H(H) -> float:
    H = check_finite("H", H)
    if not H > 1.0:
        raise ValueError(f"H must be > 1 (q = 1/H^2 < 1, eq. 12), got {H!r}")
    return H


def design_fast(plant: TwoMassPlant, *, indices: Sequence[float] | None = None,
                H: float | None = None, method: str = "closed") -> FastDesign:
    """Resonance ratio control design (eqs. 9, 15-26).

    Parameters
    ----------
    plant : TwoMassPlant
        Nominal plant.
    indices : sequence of 3 floats, optional
        Target (γ_1, γ_2, γ_3); Manabe's (2.5, 2, 2) by default. With ``H``
        given, γ_3 is ignored (it follows from q, see ``gamma``).
    H : float, optional
        Fixed resonance ratio (> 1, finite), e.g. Yuki's √5; q = 1/H^2
        (eqs. 11, 12) and the PI gains meet γ_1 and γ_2 only. Default: H from
        the indices (Hori's 0.8√5 for Manabe's).
    method : {"closed", "numeric"}, optional
        Closed form (valid for any indices, see module docstring) or a
        numerical solution of eqs. (17)-(19) (of (17), (18) with ``H``).

    Returns
    -------
    FastDesign
        Gains in the plant's units plus the normalized values.

    Raises
    ------
    ValueError
        If the indices admit no design with 0 < q < 1, or ``H`` is not > 1.
    """
    g = _indices(indices, 3)
    if H is not None:
        H = _check_H(H)
    q_fixed = None if H is None else 1.0 / H ** 2      # eq. (12)
    if method == "closed":
        if g[0] * g[1] <= 1.0:
            raise ValueError(f"indices {g} admit no fast design (need γ1 γ2 > 1)")
        q, Kp_n, KI_n = _fast_normalized_closed(g, q_fixed)
    elif method == "numeric":
        if q_fixed is None:
            q, Kp_n, KI_n = cdm.solve_indices(lambda x: fast_polynomial(*x), [0.5, 1.0, 0.5], g)
        else:                                           # γ_1, γ_2 only (two unknowns)
            Kp_n, KI_n = cdm.solve_indices(lambda x: fast_polynomial(q_fixed, *x), [1.0, 0.5], g)
            q = q_fixed
    else:
        raise ValueError(f"method must be 'closed' or 'numeric', got {method!r}")
    if not 0.0 < q < 1.0:
        raise ValueError(f"indices {g} give q = {q:.4g}; a fast design needs 0 < q < 1")
    poly = fast_polynomial(q, Kp_n, KI_n)
    R = 1.0 / q - 1.0                                   # eq. (13)
    H = 1.0 / math.sqrt(q) if H is None else H          # eq. (11)
    K = (H * H - 1.0) / plant.inertia_ratio             # eq. (9)
    wa, JL = plant.omega_a, plant.J_L
    return FastDesign(
        plant=plant, Kp=Kp_n * JL * wa, KI=KI_n * JL * wa ** 2,    # eqs. (25), (26)
        tau=(Kp_n / KI_n) / wa,                                   # eq. (24)
        indices=g, gamma=tuple(cdm.stability_indices(poly)),
        poles=np.roots(poly) * wa,
        K=K, H=H, R=R, q=q, Kp_n=Kp_n, KI_n=KI_n, tau_n=Kp_n / KI_n)


def slow_constants(indices: Sequence[float] | None = None) -> tuple[float, float, float]:
    """τ, A and B of the slow design (eqs. 36, 40, 41), for any target indices.

    Parameters
    ----------
    indices : sequence of 3 floats, optional
        Target (γ_1, γ_2, γ_3); Manabe's by default.

    Returns
    -------
    tau, A, B : float
        Normalized equivalent time constant, A = b_4/b_0 and B = 1/b_0.
    """
    g1, g2, g3 = _indices(indices, 3)
    c = 1.0 / (g1 ** 3 * g2 ** 2 * g3)
    disc = 1.0 / g1 ** 2 - 4.0 * c
    if disc < 0:
        raise ValueError(f"indices {(g1, g2, g3)} admit no slow design (b_2 = b_4 + b_0 unsolvable)")
    u = (1.0 / g1 + math.sqrt(disc)) / (2.0 * c)       # larger root: τ^2 (eq. 36)
    tau = math.sqrt(u)
    inv_b0 = tau ** 3 / (g1 ** 2 * g2) - tau           # from b_3 = 1 + b_1
    if inv_b0 <= 0:
        raise ValueError(f"indices {(g1, g2, g3)} admit no slow design (b_0 <= 0)")
    return tau, u * u * c, inv_b0                     # A = τ^4 c (eq. 40), B (eq. 41)


def _slow_normalized_closed(rho: float, g) -> tuple[float, float, float]:
    tau, A, B = slow_constants(g)
    roots = np.roots([rho * B, -A, tau, -1.0])         # eq. (39), generalized to r != p
    valid = sorted(w.real for w in roots
                   if abs(w.imag) <= 1e-12 * abs(w) and w.real > 0 and A / B - rho * w.real > 0)
    if not valid:
        raise ValueError(f"no slow design for r/p = {rho:.4g} (valid for 0 < r/p < "
                         f"{tau * A / B:.4g} with these indices)")
    w_o = valid[0]
    Kp = A / B - rho * w_o                              # eq. (42)
    return w_o, 1.0 / (B * Kp * w_o), Kp                # eq. (43)


def design_slow(plant: TwoMassPlant, *, r: float | None = None,
                indices: Sequence[float] | None = None, method: str = "closed") -> SlowDesign:
    """Slow disturbance observer design (eqs. 27-43).

    Parameters
    ----------
    plant : TwoMassPlant
        Nominal plant.
    r : float, optional
        Observer inertia / J_M0 (> 0); default p = 1 + R0 (eq. 38).
    indices : sequence of 3 floats, optional
        Target (γ_1, γ_2, γ_3); Manabe's by default. γ_4 follows (eq. 37).
    method : {"closed", "numeric"}, optional
        The closed form (eqs. 36, 39-43, generalized to any r) or a numerical
        solution of eqs. (32)-(34).

    Returns
    -------
    SlowDesign
        Gains in the plant's units plus the normalized values.

    Raises
    ------
    ValueError
        If ``r`` is not positive or no design exists for it.
    """
    g = _indices(indices, 3)
    p = 1.0 + plant.inertia_ratio                       # eq. (27)
    r = p if r is None else check_positive("r", r)      # eq. (38)
    if method == "closed":
        w_o, w_c, Kp_n = _slow_normalized_closed(r / p, g)
    elif method == "numeric":
        w_o = None
        for guess in ([0.3, 0.3, 0.6], [1.5, 0.15, 0.2], [0.15, 0.6, 0.4], [3.0, 0.15, 0.1]):
            try:  # a few generic starts (the solution moves far with r/p)
                w_o, w_c, Kp_n = cdm.solve_indices(lambda x: slow_polynomial(p, r, *x), guess, g)
                break
            except ValueError as exc:
                error = exc
        if w_o is None:
            raise ValueError(f"no slow design for r = {r:.4g}: {error}")
    else:
        raise ValueError(f"method must be 'closed' or 'numeric', got {method!r}")
    poly = slow_polynomial(p, r, w_o, w_c, Kp_n)
    wa = plant.omega_a
    Kp = Kp_n * plant.J_total * wa
    omega_c = w_c * wa
    tau_n = cdm.equivalent_time_constant(poly)          # eq. (31)
    return SlowDesign(
        plant=plant, Kp=Kp, KI=Kp * omega_c, tau=tau_n / wa, indices=g,
        gamma=tuple(cdm.stability_indices(poly)), poles=np.roots(poly) * wa,
        r=r, p=p, omega_o=w_o * wa, omega_c=omega_c, omega_o_n=w_o, omega_c_n=w_c,
        Kp_n=Kp_n, tau_n=tau_n)


def design_pi(plant: TwoMassPlant, *, tau: float | None = None,
              indices: Sequence[float] | None = None) -> PIDesign:
    """Plain PI baseline on the rigid total inertia.

    Parameters
    ----------
    plant : TwoMassPlant
        Nominal plant.
    tau : float, optional
        Equivalent time constant (s); default the fast design's τ (eq. 24)
        for the same indices.
    indices : sequence of 1 float, optional
        Target γ_1 (2.5 by default).

    Returns
    -------
    PIDesign
        Kp = γ_1 J_total / τ, KI = Kp / τ.
    """
    (g1,) = _indices(indices, 1)
    if tau is None:
        tau = _STANDARD3[0] * math.sqrt(_STANDARD3[1]) / plant.omega_a   # eqs. (21), (24)
    tau = check_positive("tau", tau)
    J = plant.J_total
    Kp = g1 * J / tau
    KI = Kp / tau
    poly = np.array([J, Kp, KI])
    return PIDesign(plant=plant, Kp=Kp, KI=KI, tau=tau, indices=(g1,),
                    gamma=tuple(cdm.stability_indices(poly)), poles=np.roots(poly))
