"""Robustness maps: simulation metrics over inertia ratio × one model error.

:func:`robustness_map` sweeps the nominal inertia ratio R0 (log-spaced over
[0.05, 20]) against one relative model error (``err_JL``, ``err_JM`` or
``err_Ks``, linearly over [-0.5, 0.5]) for one or more observers, every other
setting taken from a base :class:`~twomass.Scenario`. Each cell holds exactly
the metrics :func:`twomass.simulate` reports for that cell's scenario
(:meth:`RobustnessMap.scenario`); the runs go through the same numba batch
kernel as :func:`twomass.simulate_batch`, in a few chunks so that a caller can
show progress.

Grids are ``(n_error, n_ratio)`` arrays: rows are the model error, columns
the inertia ratio (``metrics[obs][name][i, j]`` is error ``error[i]`` at ratio
``inertia_ratio[j]``), the orientation of an image with R0 on the x axis.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _kernel as K
from ._validate import brief, check_finite
from .scenario import BOUNDS, OBSERVERS, Scenario
from .simulate import (MAX_BATCH_RUNS, METRIC_NAMES, check_n_points, check_steps, parameter_row,
                       set_real_plant)

__all__ = ["RobustnessMap", "robustness_map", "ERROR_AXES", "RATIO_RANGE", "ERROR_RANGE",
           "MAX_RUNS"]

#: Scenario fields that can be the error axis.
ERROR_AXES = ("err_JL", "err_JM", "err_Ks")

#: Swept inertia ratio range (log-spaced, endpoints included).
RATIO_RANGE = BOUNDS["inertia_ratio"]

#: Swept model error range (linear, endpoints included).
ERROR_RANGE = (-0.5, 0.5)

#: Most simulations one map may run: n_ratio * n_error * len(observers) (simulate_batch's bound).
MAX_RUNS = MAX_BATCH_RUNS

#: Grid points per axis: [min, max].
N_RANGE = (2, 200)

#: Chunks the batch is run in (progress is reported after each).
N_CHUNKS = 8

# rows a numba thread takes at a time inside a chunk (dynamic scheduling: a thread slowed
# down by another process on its core does not leave the other one idle at the chunk's end)
_THREAD_ROWS = 8

#: Output samples per cell: half simulate()'s default (a 0.05 s grid on the 50 s case), which
#: halves the kernel time; the kernel still subdivides to 1/4 rad of the fastest oscillation.
MAP_N_POINTS = 1001


@dataclass(frozen=True, eq=False)
class RobustnessMap:
    """Metrics of a grid of scenarios: model error (rows) × inertia ratio (columns).

    Attributes
    ----------
    base : Scenario
        The scenario every cell derives from (``base.replace(...)``).
    error_axis : {"err_JL", "err_JM", "err_Ks"}
        The scenario field on the error axis.
    inertia_ratio : numpy.ndarray
        Nominal R0 = J_L0/J_M0 of each column (dimensionless), shape
        ``(n_ratio,)``, log-spaced over [0.05, 20] with both endpoints.
    error : numpy.ndarray
        Relative model error of each row (dimensionless, real = nominal
        (1 + err)), shape ``(n_error,)``, linear over [-0.5, 0.5] with both
        endpoints.
    observers : tuple of str
        The observers mapped, in the order asked for.
    metrics : dict
        ``observer -> metric name -> ndarray`` of shape ``(n_error, n_ratio)``
        (row i = ``error[i]``, column j = ``inertia_ratio[j]``), the names and
        units of :data:`twomass.simulate.METRIC_NAMES` /
        :func:`twomass.compute_metrics`; ``"stable"`` is bool, the others float.
        Invalid cells (see ``valid``) hold ``inf`` and ``stable = False``;
        no entry is ever NaN. The arrays are read-only.
    valid : numpy.ndarray
        Bool, shape ``(n_error, n_ratio)``, the same for every observer: False
        where the cell's scenario does not exist or cannot be simulated (e.g.
        ``base.slow_r`` admits no slow design at that ratio; :class:`Scenario`
        then rejects the cell whatever its observer).
    invalid_reasons : tuple of str
        The distinct error messages behind the invalid cells (empty if none).
    n_points : int
        Output samples of every cell's simulation: a cell's metrics are
        ``simulate(m.scenario(o, i, j), n_points=m.n_points).metrics``.
    """

    base: Scenario
    error_axis: str
    inertia_ratio: np.ndarray
    error: np.ndarray
    observers: tuple
    metrics: dict
    valid: np.ndarray
    invalid_reasons: tuple = ()
    n_points: int = MAP_N_POINTS

    @property
    def shape(self) -> tuple:
        """Grid shape ``(n_error, n_ratio)`` of every metric array."""
        return (self.error.size, self.inertia_ratio.size)

    def scenario(self, observer: str, i_error: int, j_ratio: int) -> Scenario:
        """The scenario of one cell (e.g. to load it after a click on the map).

        Parameters
        ----------
        observer : str
            One of :attr:`observers`.
        i_error : int
            Row index, 0 <= i_error < n_error (error ``error[i_error]``).
        j_ratio : int
            Column index, 0 <= j_ratio < n_ratio (R0 ``inertia_ratio[j_ratio]``).

        Returns
        -------
        Scenario
            ``base`` with that observer, inertia ratio and error; its
            :func:`twomass.simulate` metrics are the map's values at (i, j).

        Raises
        ------
        ValueError
            On an unknown observer, an index out of range, or an invalid cell
            (the message says why the cell has no scenario).
        """
        if observer not in self.observers:
            raise ValueError(f"observer must be one of {self.observers}, got {observer!r}")
        i = _check_index("i_error", i_error, self.error.size)
        j = _check_index("j_ratio", j_ratio, self.inertia_ratio.size)
        return self.base.replace(observer=observer, inertia_ratio=float(self.inertia_ratio[j]),
                                 **{self.error_axis: float(self.error[i])})

    def nearest(self, inertia_ratio: float, error: float) -> tuple[int, int]:
        """Indices of the cell nearest to a point (e.g. the current scenario).

        Parameters
        ----------
        inertia_ratio : float
            R0 (dimensionless), > 0; the distance is taken in log R0, so a
            point beyond the range maps to the end column.
        error : float
            Relative model error on :attr:`error_axis` (dimensionless); a value
            beyond the range maps to the end row.

        Returns
        -------
        (int, int)
            ``(i_error, j_ratio)``; ties go to the lower index.
        """
        r = _finite("inertia_ratio", inertia_ratio)
        if r <= 0.0:
            raise ValueError(f"inertia_ratio must be positive, got {inertia_ratio!r}")
        e = _finite("error", error)
        j = int(np.argmin(np.abs(np.log(self.inertia_ratio) - math.log(r))))
        i = int(np.argmin(np.abs(self.error - e)))
        return i, j


def robustness_map(base: Scenario, *, error_axis: str = "err_JL", n_ratio: int = 50,
                   n_error: int = 50, observers=("fast", "slow"),
                   progress: Callable[[float], object] | None = None,
                   n_points: int = MAP_N_POINTS) -> RobustnessMap:
    """Simulation metrics over inertia ratio × one model error, per observer.

    Parameters
    ----------
    base : Scenario
        The current settings; every cell is ``base.replace(observer=...,
        inertia_ratio=..., <error_axis>=...)``, so all other fields (nominal
        J_total and K_s, the other two errors, backlash, limiter, test signals,
        cut-off, slow_r, sampling...) come from it.
    error_axis : {"err_JL", "err_JM", "err_Ks"}, optional
        The relative model error swept over [-0.5, 0.5] (dimensionless).
    n_ratio : int, optional
        Inertia ratios, log-spaced over [0.05, 20], endpoints included; in [2, 200].
    n_error : int, optional
        Error values, linear over [-0.5, 0.5], endpoints included; in [2, 200].
    observers : sequence of str or str, optional
        Distinct observers among ``"fast"``, ``"slow"``, ``"pi"``.
    progress : callable, optional
        Called as ``progress(done_fraction)`` (float in (0, 1], increasing)
        after each of ~8 chunks of simulations, the last time with 1.0.
    n_points : int, optional
        Output samples of each cell's simulation (11 .. 100001); a cell's metrics equal
        ``simulate(m.scenario(...), n_points=n_points).metrics``.

    Returns
    -------
    RobustnessMap
        Axes, metric grids of shape ``(n_error, n_ratio)`` per observer and
        the ``valid`` grid; n_ratio · n_error · len(observers) simulations of
        ``base.t_end`` seconds each, with :func:`twomass.simulate`'s numbers.

    Raises
    ------
    ValueError
        On a bad argument (the message names it), or when
        n_ratio · n_error · len(observers) exceeds :data:`MAX_RUNS` (40 000).

    Notes
    -----
    The kernel rows are built once per (observer, ratio) by
    :func:`twomass.simulate.parameter_row`; per cell only the entries a model
    error changes, the real plant (J_M, J_L, K_s) and the step count of the
    cell's own :class:`Scenario`, are written (:func:`twomass.simulate.set_real_plant`).
    """
    if not isinstance(base, Scenario):
        raise ValueError(f"base must be a twomass.Scenario, got {type(base).__name__}")
    if not isinstance(error_axis, str) or error_axis not in ERROR_AXES:
        raise ValueError(f"error_axis must be one of {ERROR_AXES}, got {error_axis!r}")
    n_ratio = _check_n("n_ratio", n_ratio)
    n_error = _check_n("n_error", n_error)
    observers = _check_observers(observers)
    n_points = check_n_points(n_points)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be a callable or None, got {type(progress).__name__}")
    n_obs = len(observers)
    if n_ratio * n_error * n_obs > MAX_RUNS:
        raise ValueError(f"n_ratio * n_error * len(observers) = {n_ratio} * {n_error} * {n_obs}"
                         f" = {n_ratio * n_error * n_obs} simulations > {MAX_RUNS}: "
                         "reduce n_ratio, n_error or observers")

    ratios = np.geomspace(*RATIO_RANGE, n_ratio)
    ratios[0], ratios[-1] = RATIO_RANGE            # exact endpoints (stay inside BOUNDS)
    errors = np.linspace(*ERROR_RANGE, n_error)
    errors[0], errors[-1] = ERROR_RANGE

    P, valid, reasons = _parameter_rows(base, observers, error_axis, ratios, errors, n_points)
    out = _run(P, valid, progress)

    metrics = {}
    for k, obs in enumerate(observers):
        grids = {}
        for m, name in enumerate(METRIC_NAMES):
            if name == "stable":
                g = (out[:, :, k, m] > 0.5) & valid
            else:
                g = np.where(valid, out[:, :, k, m], math.inf)
            g.flags.writeable = False
            grids[name] = g
        metrics[obs] = grids
    for a in (ratios, errors, valid):
        a.flags.writeable = False
    return RobustnessMap(base=base, error_axis=error_axis, inertia_ratio=ratios, error=errors,
                         observers=observers, metrics=metrics, valid=valid,
                         invalid_reasons=tuple(reasons), n_points=n_points)


# ---------------------------------------------------------------- internals
def _finite(name, value) -> float:
    try:
        return check_finite(name, value)       # also a huge int: a ValueError, no OverflowError
    except ValueError:
        raise ValueError(f"{name} must be a finite real number, got {brief(value)}") from None


def _check_n(name, value) -> int:
    lo, hi = N_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _check_index(name, value, n) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 0 <= value < n:
        raise ValueError(f"{name} must be an integer in [0, {n - 1}], got {value!r}")
    return int(value)


def _check_observers(observers) -> tuple:
    if isinstance(observers, str):
        observers = (observers,)
    try:
        observers = tuple(observers)
    except TypeError:
        raise ValueError(f"observers must be a sequence of {OBSERVERS}, "
                         f"got {observers!r}") from None
    if not observers:
        raise ValueError(f"observers must name at least one of {OBSERVERS}, got ()")
    for o in observers:
        if not isinstance(o, str) or o not in OBSERVERS:
            raise ValueError(f"observers must be among {OBSERVERS}, got {o!r}")
    if len(set(observers)) != len(observers):
        raise ValueError(f"observers must be distinct, got {observers!r}")
    return observers


def _parameter_rows(base, observers, axis, ratios, errors, n_points):
    """Kernel rows P (n_error, n_ratio, n_obs, N_PARAMS), the valid grid and its reasons."""
    n_e, n_r, n_o = errors.size, ratios.size, len(observers)
    P = np.zeros((n_e, n_r, n_o, K.N_PARAMS))
    valid = np.zeros((n_e, n_r), dtype=bool)
    reasons: dict[str, None] = {}
    for j, r in enumerate(ratios):
        try:
            s_j = base.replace(inertia_ratio=float(r))
            # real plant and step count are the cell's (below): 0 steps here is a placeholder
            rows = np.array([parameter_row(s_j.replace(observer=o), 0) for o in observers])
        except ValueError as exc:                 # e.g. slow_r admits no design at this ratio
            reasons[str(exc)] = None
            continue
        for i, e in enumerate(errors):
            try:
                c = s_j.replace(**{axis: float(e)})
                n_steps = check_steps(c, n_points)
            except ValueError as exc:             # e.g. too many steps for this real plant
                reasons[str(exc)] = None
                continue
            valid[i, j] = True
            P[i, j] = rows
            set_real_plant(P[i, j], c.real_plant(), n_steps)
    return P, valid, list(reasons)


def _run(P, valid, progress):
    """Metrics (n_error, n_ratio, n_obs, N_METRICS) of the valid rows, in chunks."""
    n_e, n_r, n_o, _ = P.shape
    out = np.zeros((n_e, n_r, n_o, K.N_METRICS))
    # rows in grid order (observer fastest, then ratio): each chunk mixes observers and
    # ratios, so that chunks take about the same time and progress advances evenly
    idx = np.flatnonzero(np.repeat(valid.ravel(), n_o))
    rows = np.ascontiguousarray(P.reshape(-1, K.N_PARAMS)[idx])
    res = np.empty((rows.shape[0], K.N_METRICS))
    n = rows.shape[0]
    bounds = np.linspace(0, n, min(N_CHUNKS, max(n, 1)) + 1).round().astype(int)
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b > a:
            K.run_batch(rows[a:b], res[a:b], chunksize=_THREAD_ROWS)
        if progress is not None and b < n:
            progress(b / n)
    out.reshape(-1, K.N_METRICS)[idx] = res
    if progress is not None:
        progress(1.0)
    return out
