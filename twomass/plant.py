"""The two-mass plant: motor inertia, flexible shaft, load inertia.

Units are SI-agnostic but must be consistent: with inertias in kg m^2 and the
shaft stiffness in N m/rad, time is in s, speeds in rad/s and torques in N m.
The paper's normalized plant (J_M0 + J_L = 1, K_s = 1, eqs. 1-2) is one
particular choice of units.

Equations of motion (Fig. 3)::

    J_M dω_M/dt = T_M - T_s
    J_L dω_L/dt = T_s - T_L
    T_s = K_s ∫(ω_M - ω_L) dt
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_finite, check_positive

__all__ = ["TwoMassPlant"]


@dataclass(frozen=True)
class TwoMassPlant:
    """Two inertias coupled by a torsional spring.

    Parameters
    ----------
    J_M : float
        Motor inertia (kg m^2), > 0.
    J_L : float
        Load inertia (kg m^2), > 0.
    K_s : float
        Shaft stiffness (N m/rad), > 0.

    Raises
    ------
    ValueError
        If a parameter is not a positive finite number; the message names it.
    """

    J_M: float
    J_L: float
    K_s: float

    def __post_init__(self):
        for name in ("J_M", "J_L", "K_s"):
            value = check_positive(name, getattr(self, name))
            object.__setattr__(self, name, value)

    @classmethod
    def normalized(cls, inertia_ratio: float, J_total: float = 1.0,
                   K_s: float = 1.0) -> "TwoMassPlant":
        """Plant with a given inertia ratio and total inertia (eqs. 1-2).

        Parameters
        ----------
        inertia_ratio : float
            R0 = J_L / J_M (dimensionless), > 0.
        J_total : float, optional
            J_M + J_L (kg m^2), > 0. The paper uses 1.
        K_s : float, optional
            Shaft stiffness (N m/rad), > 0. The paper uses 1.

        Returns
        -------
        TwoMassPlant
            J_M = J_total / (1 + R0), J_L = J_total R0 / (1 + R0).
        """
        R0 = check_positive("inertia_ratio", inertia_ratio)
        J = check_positive("J_total", J_total)
        return cls(J_M=J / (1.0 + R0), J_L=J * R0 / (1.0 + R0), K_s=K_s)

    @property
    def J_total(self) -> float:
        """Total inertia J_M + J_L (kg m^2)."""
        return self.J_M + self.J_L

    @property
    def inertia_ratio(self) -> float:
        """Inertia ratio R0 = J_L / J_M (dimensionless, eq. 5)."""
        return self.J_L / self.J_M

    @property
    def omega_a(self) -> float:
        """Anti-resonance frequency sqrt(K_s / J_L) (rad/s, eq. 4)."""
        return math.sqrt(self.K_s / self.J_L)  # eq. (4)

    @property
    def omega_r(self) -> float:
        """Resonance frequency sqrt(K_s (1/J_M + 1/J_L)) (rad/s, eq. 3)."""
        return math.sqrt(self.K_s * (1.0 / self.J_M + 1.0 / self.J_L))  # eq. (3)

    @property
    def resonance_ratio(self) -> float:
        """Resonance ratio H0 = omega_r / omega_a = sqrt(1 + R0) (eq. 5)."""
        return math.sqrt(1.0 + self.inertia_ratio)  # eq. (5)

    def with_errors(self, err_JM: float = 0.0, err_JL: float = 0.0,
                    err_Ks: float = 0.0) -> "TwoMassPlant":
        """The real plant when this one is the nominal model.

        Parameters
        ----------
        err_JM, err_JL, err_Ks : float, optional
            Relative errors (dimensionless, > -1): real = nominal * (1 + err).

        Returns
        -------
        TwoMassPlant
            The plant with J_M (1 + err_JM), J_L (1 + err_JL), K_s (1 + err_Ks).
        """
        factors = {}
        for name, err in (("err_JM", err_JM), ("err_JL", err_JL), ("err_Ks", err_Ks)):
            err = check_finite(name, err)
            if err <= -1.0:
                raise ValueError(f"{name} must be > -1 (real = nominal * (1 + err)), got {err!r}")
            factors[name] = 1.0 + err
        return TwoMassPlant(self.J_M * factors["err_JM"], self.J_L * factors["err_JL"],
                            self.K_s * factors["err_Ks"])

    def motor_polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of T_M -> ω_M (highest power first).

        Returns
        -------
        num, den : numpy.ndarray
            ``J_L s^2 + K_s`` and ``s (J_M J_L s^2 + K_s (J_M + J_L))``.
        """
        num = np.array([self.J_L, 0.0, self.K_s])
        den = np.array([self.J_M * self.J_L, 0.0, self.K_s * self.J_total, 0.0])
        return num, den

    def motor_tf(self):
        """Transfer function T_M -> ω_M (Fig. 4, Fig. 5).

        Returns
        -------
        control.TransferFunction
            ``(J_L s^2 + K_s) / (s (J_M J_L s^2 + K_s (J_M + J_L)))``.
        """
        import control

        num, den = self.motor_polynomials()
        return control.tf(num, den)
