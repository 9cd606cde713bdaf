"""Coefficient Diagram Method (Manabe): stability indices and standard forms.

Coefficient order, everywhere in twomass: **highest power first**, as in
``numpy.polyval``. A degree-n polynomial ``a_n s^n + ... + a_1 s + a_0`` is
the sequence ``[a_n, ..., a_1, a_0]``.

Definitions (paper eqs. 16-19)::

    stability index         γ_i = a_i^2 / (a_{i+1} a_{i-1}),   i = 1 .. n-1
    equivalent time const.  τ   = a_1 / a_0
    stability limit         γ_i* = 1/γ_{i+1} + 1/γ_{i-1}   (γ_0 = γ_n = ∞)

Manabe's standard form has γ_1 = 2.5 and γ_2 = ... = γ_{n-1} = 2.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ._validate import check_positive

__all__ = [
    "stability_indices",
    "equivalent_time_constant",
    "manabe_indices",
    "characteristic_polynomial",
    "stability_limits",
    "solve_indices",
    "CoefficientDiagram",
    "coefficient_diagram",
]


def _ascending(coeffs) -> np.ndarray:
    a = np.asarray(coeffs, dtype=float)
    if a.ndim != 1 or a.size < 2:
        raise ValueError(f"coeffs must be a 1-D sequence of at least 2 coefficients, got {coeffs!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"coeffs must be finite, got {coeffs!r}")
    return a[::-1]  # a[0] = a_0, ..., a[n] = a_n


def _indices_array(indices) -> np.ndarray:
    try:
        g = np.asarray(indices, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"indices must be positive finite numbers, got {indices!r}") from None
    if g.ndim != 1 or g.size < 1 or np.any(~np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f"indices must be positive finite numbers, got {indices!r}")
    return g


def stability_indices(coeffs) -> np.ndarray:
    """Stability indices of a polynomial (eqs. 17-19, 32-35).

    Parameters
    ----------
    coeffs : array_like
        Coefficients ``[a_n, ..., a_0]``, highest power first; none of
        a_0 .. a_n may be zero.

    Returns
    -------
    numpy.ndarray
        ``[γ_1, ..., γ_{n-1}]`` with γ_i = a_i^2 / (a_{i+1} a_{i-1}).
    """
    a = _ascending(coeffs)
    if np.any(a == 0.0):
        raise ValueError("stability indices need every coefficient non-zero")
    with np.errstate(over="ignore", invalid="ignore"):
        return a[1:-1] ** 2 / (a[2:] * a[:-2])


def equivalent_time_constant(coeffs) -> float:
    """Equivalent time constant τ = a_1 / a_0 (eqs. 16, 31).

    Parameters
    ----------
    coeffs : array_like
        Coefficients ``[a_n, ..., a_0]``, highest power first, a_0 != 0.

    Returns
    -------
    float
        τ in the time unit of the polynomial's variable (s).
    """
    a = _ascending(coeffs)
    if a[0] == 0.0:
        raise ValueError("equivalent time constant needs a_0 != 0")
    return float(a[1] / a[0])


def manabe_indices(order: int) -> tuple[float, ...]:
    """Manabe's standard stability indices for a polynomial of degree ``order``.

    Parameters
    ----------
    order : int
        Polynomial degree n >= 2.

    Returns
    -------
    tuple of float
        ``(2.5, 2.0, ..., 2.0)``: the n - 1 indices γ_1 .. γ_{n-1}.
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 2:
        raise ValueError(f"order must be an integer >= 2, got {order!r}")
    return (2.5,) + (2.0,) * (int(order) - 2)


def characteristic_polynomial(tau: float, indices: Sequence[float], a0: float = 1.0) -> np.ndarray:
    """Target polynomial with given τ and stability indices.

    Parameters
    ----------
    tau : float
        Equivalent time constant (s), > 0.
    indices : sequence of float
        γ_1 .. γ_{n-1}, each > 0.
    a0 : float, optional
        Constant coefficient.

    Returns
    -------
    numpy.ndarray
        ``[a_n, ..., a_0]`` with a_i = a_0 τ^i / (γ_{i-1} γ_{i-2}^2 ... γ_1^{i-1}).
    """
    g = _indices_array(indices)
    tau = check_positive("tau", tau)
    a0 = check_positive("a0", a0)
    n = g.size + 1
    a = np.empty(n + 1)
    a[0] = a0
    a[1] = a0 * tau
    for i in range(2, n + 1):
        # a_i = a_{i-1}^2 / (γ_{i-1} a_{i-2})  (definition of γ_{i-1})
        a[i] = a[i - 1] ** 2 / (g[i - 2] * a[i - 2])
    return a[::-1]


def stability_limits(indices: Sequence[float]) -> np.ndarray:
    """Manabe's stability limits γ_i* = 1/γ_{i+1} + 1/γ_{i-1}.

    Parameters
    ----------
    indices : sequence of float
        γ_1 .. γ_{n-1}.

    Returns
    -------
    numpy.ndarray
        γ_1* .. γ_{n-1}*, with 1/γ_0 = 1/γ_n = 0. A polynomial whose
        γ_i exceed 1.12 γ_i* everywhere is stable (sufficient condition).
    """
    g = _indices_array(indices)
    inv = np.concatenate(([0.0], 1.0 / g, [0.0]))
    return inv[2:] + inv[:-2]


def solve_indices(coefficients: Callable[[np.ndarray], np.ndarray], x0, targets,
                  *, tol: float = 1e-12) -> np.ndarray:
    """Solve for positive parameters that give target stability indices.

    Parameters
    ----------
    coefficients : callable
        Maps a parameter vector x (all > 0) to polynomial coefficients,
        highest power first.
    x0 : array_like
        Positive starting guess; its length is the number of unknowns m.
    targets : sequence of float
        The first m target indices γ_1 .. γ_m to match.
    tol : float, optional
        Largest accepted residual of log(γ_i / target_i).

    Returns
    -------
    numpy.ndarray
        The parameters x (> 0).

    Raises
    ------
    ValueError
        If no positive solution is found from ``x0``.
    """
    from scipy.optimize import least_squares

    x0 = np.asarray(x0, dtype=float)
    targets = np.asarray(targets, dtype=float)[: x0.size]
    if np.any(x0 <= 0):
        raise ValueError("x0 must be positive")

    def residual(logx):
        with np.errstate(all="ignore"):
            g = stability_indices(coefficients(np.exp(logx)))[: x0.size]
            r = np.log(np.abs(g) / targets)
        return np.where(np.isfinite(r) & (g > 0), r, 1e3)

    sol = least_squares(residual, np.log(x0), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    if not sol.success or np.max(np.abs(residual(sol.x))) > tol:
        raise ValueError(f"no positive solution for indices {targets.tolist()} (residual "
                         f"{np.max(np.abs(residual(sol.x))):.3g})")
    return np.exp(sol.x)


@dataclass(frozen=True)
class CoefficientDiagram:
    """Data of Manabe's coefficient diagram of one polynomial.

    Attributes
    ----------
    order : numpy.ndarray
        i = 0 .. n.
    a : numpy.ndarray
        a_0 .. a_n (ascending powers), in the polynomial's units.
    gamma : numpy.ndarray
        γ_1 .. γ_{n-1} (eqs. 17-19, 32-35), at ``order[1:-1]``.
    gamma_star : numpy.ndarray
        Stability limits γ_1* .. γ_{n-1}* = 1/γ_{i+1} + 1/γ_{i-1}.
    tau : float
        Equivalent time constant a_1/a_0 (s; eqs. 16, 31).
    """

    order: np.ndarray = field(repr=False)
    a: np.ndarray
    gamma: np.ndarray
    gamma_star: np.ndarray
    tau: float

    @property
    def margin(self) -> np.ndarray:
        """γ_i / γ_i*: above 1.12 at every i is Manabe's sufficient condition for stability.

        Returns
        -------
        numpy.ndarray
        """
        return self.gamma / self.gamma_star


def coefficient_diagram(coeffs) -> CoefficientDiagram:
    """Coefficients, stability indices and stability limits for a coefficient diagram.

    Parameters
    ----------
    coeffs : array_like
        ``[a_n, ..., a_0]``, highest power first, all positive (a polynomial with a
        coefficient <= 0 has a root in the closed right half plane).

    Returns
    -------
    CoefficientDiagram

    Raises
    ------
    ValueError
        If a coefficient is not positive, naming it.
    """
    a = _ascending(coeffs)
    if a.size < 3:
        raise ValueError("a coefficient diagram needs a polynomial of degree 2 or more")
    bad = np.flatnonzero(a <= 0.0)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"a_{i} = {a[i]:.4g} is not positive: the polynomial is unstable "
                         "and has no coefficient diagram")
    gamma = a[1:-1] ** 2 / (a[2:] * a[:-2])                       # eqs. (17)-(19)
    return CoefficientDiagram(order=np.arange(a.size), a=a, gamma=gamma,
                              gamma_star=stability_limits(gamma), tau=float(a[1] / a[0]))
