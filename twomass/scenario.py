"""A simulation scenario: nominal plant, model error, nonlinearities and test signals.

The defaults are the paper's simulation conditions (Figs. 13-15) made
concrete: real motor inertia +10 %, load inertia +20 %, shaft stiffness
-10 %, backlash ±0.01, torque limiter ±1.2, a unit speed step at t = 0 and a
load torque step of 0.5 at t = 25.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from ._validate import check_range

__all__ = ["Scenario", "BOUNDS", "OBSERVERS"]

#: Observer choices: fast (resonance ratio control), slow, plain PI baseline.
OBSERVERS = ("fast", "slow", "pi")

#: Closed bounds of every numeric field (``torque_limit`` also takes ``inf``).
BOUNDS: dict[str, tuple[float, float]] = {
    "inertia_ratio": (0.05, 20.0),
    "J_total": (1e-6, 1e6),
    "K_s": (1e-6, 1e6),
    "err_JM": (-0.5, 0.5),
    "err_JL": (-0.5, 0.5),
    "err_Ks": (-0.5, 0.5),
    "backlash": (0.0, 1.0),
    "torque_limit": (1e-6, 1e6),
    "ref_step": (-100.0, 100.0),
    "disturbance_step": (-100.0, 100.0),
    "disturbance_time": (0.0, 1000.0),
    "t_end": (0.1, 1000.0),
    "fast_cutoff_ratio": (2.0, 200.0),
    "slow_r": (0.01, 100.0),
    "sample_time": (0.0, 1.0),
}

#: Most controller samples one run may take (t_end / sample_time).
MAX_SAMPLES = 200_000


@dataclass(frozen=True)
class Scenario:
    """One nonlinear simulation case, validated on construction.

    Parameters
    ----------
    inertia_ratio : float
        Nominal R0 = J_L/J_M, in [0.05, 20].
    J_total : float
        Nominal J_M + J_L (kg m^2), in [1e-6, 1e6].
    K_s : float
        Nominal shaft stiffness (N m/rad), in [1e-6, 1e6].
    observer : {"fast", "slow", "pi"}
        Which controller runs.
    err_JM, err_JL, err_Ks : float
        Relative model errors, each in [-0.5, 0.5]: real = nominal (1 + err).
    backlash : float
        Dead-zone half-width b of the shaft twist (rad), in [0, 1].
    torque_limit : float
        Motor torque limit (N m), in [1e-6, 1e6], or ``math.inf`` for none.
    ref_step : float
        Speed reference step at t = 0 (rad/s), in [-100, 100].
    disturbance_step : float
        Load torque step (N m), in [-100, 100].
    disturbance_time : float
        Time of the load step (s), in [0, t_end].
    t_end : float
        Simulated time (s), in [0.1, 1000].
    fast_cutoff_ratio : float
        Fast observer cut-off / nominal ω_r (eq. 3), in [2, 200].
    slow_r : float or None
        Slow observer's r (observer inertia / J_M0), in [0.01, 100] and
        admitting a design; None means p = 1 + R0 (eq. 38).
    anti_windup : bool
        Back-calculation anti-windup of the PI integrator.
    sample_time : float
        Controller period (s), 0 for continuous; at most t_end and
        t_end / sample_time <= 200 000.

    Raises
    ------
    ValueError
        Naming the field and its range.
    """

    inertia_ratio: float = 1.0
    J_total: float = 1.0
    K_s: float = 1.0
    observer: str = "fast"
    err_JM: float = 0.1
    err_JL: float = 0.2
    err_Ks: float = -0.1
    backlash: float = 0.01
    torque_limit: float = 1.2
    ref_step: float = 1.0
    disturbance_step: float = 0.5
    disturbance_time: float = 25.0
    t_end: float = 50.0
    fast_cutoff_ratio: float = 20.0
    slow_r: float | None = None
    anti_windup: bool = False
    sample_time: float = 0.0

    def __post_init__(self):
        if self.observer not in OBSERVERS:
            raise ValueError(f"observer must be one of {OBSERVERS}, got {self.observer!r}")
        if not isinstance(self.anti_windup, bool):
            raise ValueError(f"anti_windup must be True or False, got {self.anti_windup!r}")
        for name, (lo, hi) in BOUNDS.items():
            value = getattr(self, name)
            if name == "slow_r" and value is None:
                continue
            value = check_range(name, value, lo, hi, allow_inf=(name == "torque_limit"))
            object.__setattr__(self, name, value)
        if self.disturbance_time > self.t_end:
            raise ValueError(f"disturbance_time must be in [0, t_end = {self.t_end:g}], "
                             f"got {self.disturbance_time!r}")
        if self.sample_time > 0 and (self.sample_time > self.t_end
                                     or self.t_end / self.sample_time > MAX_SAMPLES):
            raise ValueError(f"sample_time must be 0 or in [t_end/{MAX_SAMPLES}, t_end] = "
                             f"[{self.t_end / MAX_SAMPLES:g}, {self.t_end:g}], got {self.sample_time!r}")
        if self.slow_r is not None:
            try:
                _designs(self.inertia_ratio, self.J_total, self.K_s, self.slow_r)
            except ValueError as exc:
                raise ValueError(f"slow_r = {self.slow_r:g} admits no slow design: {exc}") from None

    # -- derived objects -------------------------------------------------
    def nominal_plant(self):
        """The nominal plant the controllers are designed for.

        Returns
        -------
        TwoMassPlant
        """
        return _designs(self.inertia_ratio, self.J_total, self.K_s, self.slow_r)[0]

    def real_plant(self):
        """The real plant: nominal × (1 + error).

        Returns
        -------
        TwoMassPlant
        """
        return self.nominal_plant().with_errors(self.err_JM, self.err_JL, self.err_Ks)

    def design(self, observer: str | None = None):
        """The nominal design for an observer (cached).

        Parameters
        ----------
        observer : {"fast", "slow", "pi"}, optional
            Default: this scenario's observer.

        Returns
        -------
        FastDesign, SlowDesign or PIDesign
        """
        observer = self.observer if observer is None else observer
        if observer not in OBSERVERS:
            raise ValueError(f"observer must be one of {OBSERVERS}, got {observer!r}")
        _, fast, slow, pi = _designs(self.inertia_ratio, self.J_total, self.K_s, self.slow_r)
        return {"fast": fast, "slow": slow, "pi": pi}[observer]

    def loop(self, observer: str | None = None, *, real: bool = True):
        """The linear closed loop of this scenario (no backlash, no limit).

        Parameters
        ----------
        observer : {"fast", "slow", "pi"}, optional
            Default: this scenario's observer.
        real : bool, optional
            Apply the design to the real plant (default) or the nominal one.

        Returns
        -------
        ClosedLoop
        """
        from .loops import closed_loop

        plant = self.real_plant() if real else self.nominal_plant()
        return closed_loop(self.design(observer), plant, fast_cutoff_ratio=self.fast_cutoff_ratio)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (validated).

        Parameters
        ----------
        **changes
            Field values.

        Returns
        -------
        Scenario
        """
        return dataclasses.replace(self, **changes)

    # -- JSON ------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every field (``torque_limit`` ``None`` = no limit).

        Returns
        -------
        dict
        """
        d = dataclasses.asdict(self)
        if math.isinf(d["torque_limit"]):
            d["torque_limit"] = None
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Scenario":
        """Inverse of :meth:`to_dict`; unknown keys are an error.

        Parameters
        ----------
        data : mapping
            Field values; missing fields take their defaults;
            ``torque_limit`` may be ``None``, ``"off"`` or ``"inf"`` (no limit).

        Returns
        -------
        Scenario
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown scenario field(s): {', '.join(map(str, unknown))}")
        data = dict(data)
        if "torque_limit" in data and (data["torque_limit"] is None
                                       or str(data["torque_limit"]).lower() in ("off", "inf")):
            data["torque_limit"] = math.inf
        return cls(**data)


@functools.lru_cache(maxsize=4096)
def _designs(inertia_ratio, J_total, K_s, slow_r):
    from .design import design_fast, design_pi, design_slow
    from .plant import TwoMassPlant

    plant = TwoMassPlant.normalized(inertia_ratio, J_total, K_s)
    return plant, design_fast(plant), design_slow(plant, r=slow_r), design_pi(plant)
