"""Tolerance analysis: N-dimensional sweeps and Monte Carlo over a scenario's fields.

:func:`sweep` runs every combination of given values of any number of :class:`Scenario`
fields; :func:`monte_carlo` draws every toleranced field at once from its distribution and
says how likely each controller meets a specification. Both run in **batches** of scenarios
(:data:`BATCH` per batch, each one :func:`twomass.simulate_batch` call, the same metrics
:func:`twomass.simulate` reports): on this machine's numba threads by default, or as one task
per batch on a Dask cluster [1]_ (``client=`` a ``dask.distributed.Client``, or the address in
``TWOMASS_DASK_SCHEDULER``). A single run (~0.5 ms) is far below Dask's per-task overhead
(~1 ms), so work travels in batches of at least 1,000 runs.

The results do not depend on where they ran: a batch's scenarios, and for a Monte Carlo its
random samples (a generator seeded with ``(seed, batch index)``, not per worker), are made
from the batch's index alone, and the kernel's result for a scenario does not depend on the
batch it is in.

The Monte Carlo's probability of meeting the specification comes with a 95 % Wilson score
interval [2]_: with k of n samples meeting it, p̂ = k/n, z = 1.96,

    (p̂ + z²/2n ± z √(p̂(1 - p̂)/n + z²/4n²)) / (1 + z²/n).

References
----------
.. [1] Dask Development Team, *Dask: Library for dynamic task scheduling*, 2016,
       https://dask.org (``dask.distributed``: ``Client.map``, ``as_completed``).
.. [2] E. B. Wilson, "Probable inference, the law of succession, and statistical inference",
       J. Amer. Statist. Assoc. 22(158), 1927, pp. 209-212.
"""
from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .scenario import BOUNDS, OBSERVERS, Scenario
from .simulate import METRIC_NAMES, simulate_batch

__all__ = ["sweep", "monte_carlo", "MonteCarloResult", "wilson_interval", "connect", "BATCH",
           "MAX_SWEEP_RUNS", "MAX_SAMPLES", "SPEC_METRICS", "DISTRIBUTIONS", "SCHEDULER_ENV",
           "scheduler_address", "environment_client"]

#: Scenarios per batch (one simulate_batch call; one Dask task).
BATCH = 1000
#: Most runs (cells × observers) one sweep may take.
MAX_SWEEP_RUNS = 10_000_000
#: Most samples one Monte Carlo may draw (per observer).
MAX_SAMPLES = 2_000_000
#: Metrics a specification may bound from above (``"stable": True`` asks for stability).
SPEC_METRICS = tuple(m for m in METRIC_NAMES if m != "stable")
#: Distributions of :func:`monte_carlo`'s ``spread``.
DISTRIBUTIONS = ("uniform", "normal")
#: Environment variable naming a Dask scheduler (``tcp://host:8786``) used when no client is
#: given.
SCHEDULER_ENV = "TWOMASS_DASK_SCHEDULER"
#: How long a connection to a Dask scheduler may take.
CONNECT_TIMEOUT = "10s"
#: Failing samples a Monte Carlo keeps per observer (the first ones drawn).
N_FAILED = 20
#: Quantiles reported per metric.
QUANTILES = (0.05, 0.5, 0.95)
#: Fields that cannot be swept or toleranced (not numbers).
_NOT_NUMERIC = ("observer", "anti_windup", "computation_delay", "discretization",
                "reference_path")


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a proportion k/n (module docstring, [2]_).

    Parameters
    ----------
    k, n : int
        Successes and trials, 0 <= k <= n, n > 0.
    z : float, optional
        Normal quantile (default: 95 %).

    Returns
    -------
    (float, float)

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(0, 10)]
    [0.0, 0.2775]
    """
    if not (isinstance(n, (int, np.integer)) and n > 0 and 0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n and n > 0, got k={k!r}, n={n!r}")
    p = k / n
    d = 1 + z * z / n
    c = p + z * z / (2 * n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max((c - h) / d, 0.0), min((c + h) / d, 1.0)


# -- checks -------------------------------------------------------------------------------------
def _check_field(name) -> str:
    if not isinstance(name, str) or name not in BOUNDS or name in _NOT_NUMERIC:
        numeric = ", ".join(sorted(BOUNDS))
        raise ValueError(f"{name!r} is not a numeric Scenario field; the fields are {numeric}")
    return name


def _check_observers(observers) -> tuple:
    obs = tuple(observers)
    if not obs or any(o not in OBSERVERS for o in obs) or len(set(obs)) != len(obs):
        raise ValueError(f"observers must be distinct names among {OBSERVERS}, got {obs!r}")
    return obs


def _check_axes(axes) -> dict:
    if not isinstance(axes, Mapping) or not axes:
        raise ValueError("axes must map at least one Scenario field to its values")
    out = {}
    for name, values in axes.items():
        _check_field(name)
        try:
            v = np.asarray(values, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"axes[{name!r}] must be numbers, got {values!r:.60}") from None
        lo, hi = BOUNDS[name]
        if v.size == 0 or not np.all(np.isfinite(v)) or np.any((v < lo) | (v > hi)):
            raise ValueError(f"axes[{name!r}] must be 1 or more finite values in [{lo:g}, "
                             f"{hi:g}], got {values!r:.60}")
        out[name] = v
    return out


def _check_spread(spread) -> dict:
    if not isinstance(spread, Mapping) or not spread:
        raise ValueError("spread must map at least one Scenario field to a distribution")
    out = {}
    for name, dist in spread.items():
        _check_field(name)
        lo, hi = BOUNDS[name]
        if not (isinstance(dist, (tuple, list)) and len(dist) == 3 and dist[0] in DISTRIBUTIONS):
            raise ValueError(f"spread[{name!r}] must be ('uniform', low, high) or ('normal', "
                             f"mean, sd), got {dist!r:.60}")
        kind = dist[0]
        try:
            a, b = float(dist[1]), float(dist[2])
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"spread[{name!r}]: {dist!r:.60} has a value that is not a "
                             "number") from None
        if not (math.isfinite(a) and math.isfinite(b)):
            raise ValueError(f"spread[{name!r}]: the values must be finite, got {dist!r:.60}")
        if kind == "uniform" and not (lo <= a < b <= hi):
            raise ValueError(f"spread[{name!r}]: a uniform range must lie in {name}'s bounds "
                             f"[{lo:g}, {hi:g}] with low < high, got ({a:g}, {b:g})")
        if kind == "normal" and not (lo <= a <= hi and b > 0):
            raise ValueError(f"spread[{name!r}]: a normal's mean must lie in [{lo:g}, {hi:g}] "
                             f"and its sd be > 0, got mean {a:g}, sd {b:g}")
        out[name] = (kind, a, b)
    return out


def _check_spec(spec) -> dict:
    if not isinstance(spec, Mapping) or not spec:
        raise ValueError(f"spec must bound at least one of {SPEC_METRICS} or ask 'stable': True")
    out = {}
    for key, limit in spec.items():
        if key == "stable":
            if limit is not True and limit is not False:
                raise ValueError(f"spec['stable'] must be True or False, got {limit!r:.60}")
            out[key] = limit
            continue
        if key not in SPEC_METRICS:
            raise ValueError(f"spec: {key!r} is not a metric; the metrics are "
                             f"{', '.join(SPEC_METRICS)} and 'stable'")
        if isinstance(limit, bool) or not isinstance(limit, (int, float, np.floating)) \
                or not math.isfinite(float(limit)):
            raise ValueError(f"spec[{key!r}] must be a finite number (an upper limit), got "
                             f"{limit!r:.60}")
        out[key] = float(limit)
    return out


def _check_base(base) -> Scenario:
    if not isinstance(base, Scenario):
        raise ValueError(f"base must be a twomass.Scenario, got {type(base).__name__}")
    return base


# -- one batch (what a worker runs) ----------------------------------------------------------
def run_batch(base: dict, columns: dict, observers: tuple) -> dict:
    """Metrics of one batch: the base scenario with ``columns`` of field values.

    Parameters
    ----------
    base : dict
        :meth:`Scenario.to_dict` of the base.
    columns : dict
        Field -> array of values, one per scenario of the batch (all of one length n).
    observers : tuple of str

    Returns
    -------
    dict
        Metric -> array (n, len(observers)) (NaN where a combination is not a valid
        Scenario), and ``"valid"`` (n,) bool.
    """
    n = len(next(iter(columns.values()))) if columns else 0
    valid = np.zeros(n, dtype=bool)
    scenarios, where = [], []
    base_s = Scenario.from_dict(base)
    for i in range(n):
        try:
            s = base_s.replace(**{k: float(v[i]) for k, v in columns.items()})
            cases = [s.replace(observer=o) for o in observers]
        except ValueError:
            continue
        valid[i] = True
        scenarios.extend(cases)
        where.append(i)
    out = {m: np.full((n, len(observers)), np.nan) for m in METRIC_NAMES}
    if scenarios:
        res = simulate_batch(scenarios)
        idx = np.asarray(where)
        for m in METRIC_NAMES:
            out[m][idx] = np.asarray(res[m], dtype=float).reshape(len(where), len(observers))
    out["valid"] = valid
    return out


def connect(address: str, source: str = "the scheduler"):
    """A ``dask.distributed.Client`` to the scheduler at ``address``.

    Parameters
    ----------
    address : str
        ``tcp://host:8786``.
    source : str, optional
        Where the address came from, for the messages (``--scheduler``, the environment).

    Returns
    -------
    dask.distributed.Client

    Raises
    ------
    ValueError
        Without dask.distributed, or when the scheduler cannot be reached within
        :data:`CONNECT_TIMEOUT`.
    """
    try:
        from dask.distributed import Client
    except ImportError:
        raise ValueError(f"{source} needs dask.distributed (pip install twomass[cluster])") \
            from None
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"the Dask scheduler at {address!r} ({source}) cannot be reached: "
                         f"{exc}") from None


#: The client of each address named by :data:`SCHEDULER_ENV`, made once per process.
_ENV_CLIENTS: dict = {}


def scheduler_address() -> str:
    """The scheduler address named by :data:`SCHEDULER_ENV`, stripped ("" when it is unset).

    Returns
    -------
    str
    """
    return os.environ.get(SCHEDULER_ENV, "").strip()


def environment_client():
    """The client to the scheduler named by :data:`SCHEDULER_ENV` (made once per process and
    address), or None when the variable is unset or empty.

    Returns
    -------
    dask.distributed.Client or None

    Raises
    ------
    ValueError
        The scheduler cannot be reached (see :func:`connect`).
    """
    address = scheduler_address()
    if not address:
        return None
    if address not in _ENV_CLIENTS:
        _ENV_CLIENTS[address] = connect(address, SCHEDULER_ENV)
    return _ENV_CLIENTS[address]


def _client(client):
    """The Dask client to use: ``client``; None for ``False`` (this machine's threads, whatever
    the environment says); else :func:`environment_client`."""
    if client is False:
        return None
    if client is not None:
        return client
    return environment_client()


def _run(tasks: list, observers, base: dict, client, progress) -> list:
    """Each task's run_batch result, in order (locally or as one Dask task each)."""
    client = _client(client)
    results = [None] * len(tasks)
    if client is None:
        for k, columns in enumerate(tasks):
            results[k] = run_batch(base, columns, observers)
            if progress is not None:
                progress((k + 1) / len(tasks))
        return results
    from dask.distributed import as_completed

    futures = client.map(run_batch, [base] * len(tasks), tasks, [observers] * len(tasks),
                         pure=False)
    order = {f.key: k for k, f in enumerate(futures)}
    done = 0
    for future in as_completed(futures):
        results[order[future.key]] = future.result()
        done += 1
        if progress is not None:
            progress(done / len(tasks))
    return results


# -- the sweep ---------------------------------------------------------------------------------
def sweep(base: Scenario, axes: Mapping, *, observers=("fast", "slow"), client=None,
          progress: Callable[[float], None] | None = None):
    """Every combination of the given values of some Scenario fields, for each observer.

    Parameters
    ----------
    base : Scenario
        Every field not in ``axes`` (its ``observer`` is replaced by each of ``observers``).
    axes : mapping
        Field -> 1-D values (within the field's bounds), any number of fields; the grid is
        their outer product.
    observers : sequence of str, optional
    client : dask.distributed.Client or False, optional
        Run one task per :data:`BATCH` cells on this cluster (default: the scheduler in
        ``TWOMASS_DASK_SCHEDULER``, or this machine's threads; ``False``: this machine's
        threads even when the variable is set).
    progress : callable, optional
        Called with the fraction done after each batch.

    Returns
    -------
    xarray.Dataset
        One dimension per axis (its coordinate the values given) plus ``observer``; one
        variable per metric of :func:`twomass.simulate` (NaN where the combination is not a
        valid Scenario), ``valid``; attributes ``base`` (the base's :meth:`Scenario.to_dict`
        as JSON) and ``axes`` (their order). It saves to netCDF or Zarr as it is.

    Raises
    ------
    ValueError
        An unknown or non-numeric field, values outside its bounds, more than
        :data:`MAX_SWEEP_RUNS` runs, a bad observer.
    """
    import xarray as xr

    base = _check_base(base)
    axes = _check_axes(axes)
    observers = _check_observers(observers)
    shape = tuple(v.size for v in axes.values())
    n_cells = math.prod(shape)
    if n_cells * len(observers) > MAX_SWEEP_RUNS:
        raise ValueError(f"a sweep takes at most MAX_SWEEP_RUNS = {MAX_SWEEP_RUNS:,} runs, got "
                         f"{n_cells:,} cells x {len(observers)} observers")
    grids = np.meshgrid(*axes.values(), indexing="ij")
    flat = {name: g.ravel() for name, g in zip(axes, grids)}
    tasks = [{k: v[a:a + BATCH] for k, v in flat.items()} for a in range(0, n_cells, BATCH)]
    results = _run(tasks, observers, base.to_dict(), client, progress)
    dims = (*axes, "observer")
    data = {}
    for m in METRIC_NAMES:
        values = np.concatenate([r[m] for r in results]).reshape(*shape, len(observers))
        data[m] = (dims, values)
    data["valid"] = (dims[:-1], np.concatenate([r["valid"] for r in results]).reshape(shape))
    coords = {**{k: v for k, v in axes.items()}, "observer": list(observers)}
    return xr.Dataset(data, coords=coords,
                      attrs={"base": json.dumps(base.to_dict()), "axes": json.dumps(list(axes)),
                             "twomass": "sweep"})


# -- the Monte Carlo ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MonteCarloResult:
    """What :func:`monte_carlo` found.

    Attributes
    ----------
    observers : tuple of str
    n : int
        Samples drawn (the same samples for every observer).
    n_valid : int
        Samples that are valid Scenarios (the rest, e.g. a slow_r that admits no design,
        count as not meeting the spec).
    met : dict
        Observer -> number of samples meeting the spec.
    probability : dict
        Observer -> met / n.
    interval : dict
        Observer -> 95 % Wilson interval of the probability.
    quantiles : dict
        Observer -> metric -> {q: value} for q in :data:`QUANTILES` (valid samples).
    failed : dict
        Observer -> list of the first :data:`N_FAILED` samples that do not meet the spec, each
        a dict of the toleranced fields' values plus ``"sample"`` (its index).
    spec, spread : dict
        As given (checked).
    seed : int
    metrics : dict
        Observer -> metric -> float32 array of every sample (NaN where invalid).
    samples : dict
        Field -> array of every sample's value.
    """

    observers: tuple
    n: int
    n_valid: int
    met: dict
    probability: dict
    interval: dict
    quantiles: dict
    failed: dict
    spec: dict
    spread: dict
    seed: int
    metrics: dict = field(repr=False)
    samples: dict = field(repr=False)

    def scenario(self, base: Scenario, sample: int, observer: str) -> Scenario:
        """The Scenario of one sample (e.g. a failing one, to look at with simulate).

        Parameters
        ----------
        base : Scenario
            The base the Monte Carlo ran on.
        sample : int
            Its index, 0 <= sample < n.
        observer : str

        Returns
        -------
        Scenario
        """
        if not (isinstance(sample, (int, np.integer)) and 0 <= sample < self.n):
            raise ValueError(f"sample must be an index in [0, {self.n - 1}], got {sample!r}")
        return base.replace(observer=observer,
                            **{k: float(v[sample]) for k, v in self.samples.items()})

    def to_dict(self) -> dict:
        """JSON-ready summary: what ``twomass monte-carlo --out FILE.json`` writes.

        Returns
        -------
        dict
        """
        def num(v):
            return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v
        return {"n": self.n, "n_valid": self.n_valid, "seed": self.seed,
                "spec": self.spec, "spread": {k: list(v) for k, v in self.spread.items()},
                "observers": {o: {"met": int(self.met[o]), "probability": self.probability[o],
                                  "interval": list(self.interval[o]),
                                  "quantiles": {m: {str(q): num(x) for q, x in qs.items()}
                                                for m, qs in self.quantiles[o].items()},
                                  "failed": self.failed[o]}
                              for o in self.observers}}


def _draw(spread: dict, n: int, seed: int, batch: int) -> dict:
    """A batch's samples: a generator seeded with (seed, batch index); fields in sorted order;
    each clipped to its field's bounds."""
    rng = np.random.default_rng([seed, batch])
    out = {}
    for name in sorted(spread):
        kind, a, b = spread[name]
        x = rng.uniform(a, b, n) if kind == "uniform" else rng.normal(a, b, n)
        lo, hi = BOUNDS[name]
        out[name] = np.clip(x, lo, hi)
    return out


def _meets(metrics: dict, spec: dict, valid: np.ndarray) -> np.ndarray:
    """(n, n_obs) bool: every limit of the spec met (and the sample valid)."""
    ok = np.repeat(valid[:, None], metrics["overshoot"].shape[1], axis=1)
    for key, limit in spec.items():
        if key == "stable":
            if limit:
                ok &= metrics["stable"] > 0.5
        else:
            with np.errstate(invalid="ignore"):
                ok &= metrics[key] <= limit
    return ok


def monte_carlo(base: Scenario, spread: Mapping, n: int, *, spec: Mapping, seed: int = 0,
                observers=("fast", "slow"), client=None,
                progress: Callable[[float], None] | None = None) -> MonteCarloResult:
    """How likely each controller meets a specification with every tolerance at once.

    Parameters
    ----------
    base : Scenario
        Every field not in ``spread``.
    spread : mapping
        Field -> ``("uniform", low, high)`` (within the field's bounds) or ``("normal", mean,
        sd)`` (mean within the bounds, sd > 0); samples are clipped to the field's bounds.
    n : int
        Samples, 1 to :data:`MAX_SAMPLES`; each runs once per observer.
    spec : mapping
        Upper limits of metrics (e.g. ``{"overshoot": 0.2, "settling_time": 15}``) and
        ``"stable": True``.
    seed : int, optional
        The samples of batch k come from ``numpy.random.default_rng([seed, k])``.
    observers : sequence of str, optional
    client : dask.distributed.Client, optional
        As in :func:`sweep`.
    progress : callable, optional
        Called with the fraction done after each batch.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        Bad spread, spec, n, seed or observers; an unreachable scheduler.
    """
    base = _check_base(base)
    spread = _check_spread(spread)
    spec = _check_spec(spec)
    observers = _check_observers(observers)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= MAX_SAMPLES:
        raise ValueError(f"n must be an integer in [1, {MAX_SAMPLES:,}], got {n!r:.60}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r:.60}")
    n, seed = int(n), int(seed)
    tasks = [_draw(spread, min(BATCH, n - a), seed, k) for k, a in enumerate(range(0, n, BATCH))]
    results = _run(tasks, observers, base.to_dict(), client, progress)
    samples = {k: np.concatenate([t[k] for t in tasks]) for k in spread}
    valid = np.concatenate([r["valid"] for r in results])
    metrics = {m: np.concatenate([r[m] for r in results]) for m in METRIC_NAMES}
    ok = _meets(metrics, spec, valid)
    met, prob, interval, quantiles, failed, per_obs = {}, {}, {}, {}, {}, {}
    for j, o in enumerate(observers):
        k = int(ok[:, j].sum())
        met[o], prob[o], interval[o] = k, k / n, wilson_interval(k, n)
        quantiles[o] = {}
        for m in SPEC_METRICS:
            v = metrics[m][valid, j]
            v = v[np.isfinite(v)]
            quantiles[o][m] = ({q: float(x) for q, x in zip(QUANTILES, np.quantile(v, QUANTILES))}
                               if v.size else {q: None for q in QUANTILES})
        bad = np.flatnonzero(~ok[:, j])[:N_FAILED]
        failed[o] = [{"sample": int(i), **{f: float(samples[f][i]) for f in samples}}
                     for i in bad]
        per_obs[o] = {m: metrics[m][:, j].astype(np.float32) for m in METRIC_NAMES}
    return MonteCarloResult(observers, n, int(valid.sum()), met, prob, interval, quantiles,
                            failed, spec, spread, seed, per_obs, samples)
