"""One disturbance-observer model serves the fast, the slow and the no-observer case.

The first-order observer on the motor side (Figs. 6 and 11) estimates the
disturbance torque with the nominal inertia J_n and cut-off ω_o::

    d̂ = ω_o / (s + ω_o) · (T_M - J_n s ω_M)

and the applied torque mixes the speed controller's output u with it::

    T_M = a u + b d̂

=========================  =========  =========  ===========  ==============
observer                   a          b          J_n          ω_o
=========================  =========  =========  ===========  ==============
fast (resonance ratio)     K          1 - K      J_M0         high (or ∞)
slow (Umida, Iwata)        1          1          r J_M0       design value
plain PI (no observer)     1          0          (unused)     (unused)
=========================  =========  =========  ===========  ==============

Eliminating d̂ gives two transfer functions that everything else uses::

    T_M = G_u(s) u - G_w(s) ω_M
    G_u = a (s + ω_o) / F,   G_w = b ω_o J_n s / F,   F = s + (1 - b) ω_o

For ω_o -> ∞ (the paper's ideal fast observer, b != 1) they tend to
G_u = a / (1 - b) and G_w = b J_n s / (1 - b); for the fast observer this is
T_M = T_M' - (1 - K)/K J_M0 s ω_M, the virtual motor inertia J_M0 / K (eq. 6).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import check_finite

__all__ = ["DisturbanceObserver"]


@dataclass(frozen=True)
class DisturbanceObserver:
    """Motor-side first-order disturbance observer with partial compensation.

    Parameters
    ----------
    input_gain : float
        a, the gain from the speed controller's output to the torque (K for
        the fast observer, 1 otherwise).
    feedback_gain : float
        b, the fraction of d̂ fed back (1 - K fast, 1 slow, 0 none).
    J_n : float
        Nominal inertia used by the observer (kg m^2), > 0.
    omega_o : float
        Cut-off frequency (rad/s), > 0; ``math.inf`` is the ideal observer
        (not allowed with ``feedback_gain == 1``).
    """

    input_gain: float
    feedback_gain: float
    J_n: float
    omega_o: float

    def __post_init__(self):
        check_finite("input_gain", self.input_gain)
        check_finite("feedback_gain", self.feedback_gain)
        if self.input_gain == 0.0:
            raise ValueError("input_gain must be non-zero")
        if not (check_finite("J_n", self.J_n) > 0):
            raise ValueError(f"J_n must be positive, got {self.J_n!r}")
        if not (self.omega_o > 0):
            raise ValueError(f"omega_o must be positive, got {self.omega_o!r}")
        if self.ideal and self.feedback_gain == 1.0:
            raise ValueError("an ideal (omega_o = inf) observer needs feedback_gain != 1")

    @property
    def ideal(self) -> bool:
        """True when the observer dynamics are neglected (ω_o = ∞)."""
        return math.isinf(self.omega_o)

    def polynomials(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Numerators of G_u, G_w and their common denominator F.

        Returns
        -------
        num_u, num_w, F : numpy.ndarray
            Coefficients, highest power first, with
            ``T_M = (num_u u - num_w ω_M) / F``.
        """
        a, b, J_n, w = self.input_gain, self.feedback_gain, self.J_n, self.omega_o
        if self.ideal:
            return np.array([a / (1.0 - b)]), np.array([b * J_n / (1.0 - b), 0.0]), np.array([1.0])
        if b == 0.0:  # no observer feedback: F and (s + ω_o) cancel exactly
            return np.array([a]), np.array([0.0]), np.array([1.0])
        return a * np.array([1.0, w]), np.array([b * w * J_n, 0.0]), np.array([1.0, (1.0 - b) * w])
