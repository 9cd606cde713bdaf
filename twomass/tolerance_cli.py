"""The ``twomass sweep`` and ``twomass monte-carlo`` sub-commands (:mod:`twomass.tolerance`).

A JSON file states the run::

    sweep:        {"base": {...Scenario fields...},
                   "axes": {"inertia_ratio": [0.5, 1, 2],                  # values, or
                            "err_JL": {"start": -0.3, "stop": 0.3, "num": 7}},   # a range
                   "observers": ["fast", "slow"]}
    monte-carlo:  {"base": {...}, "spread": {"err_JL": ["uniform", -0.2, 0.2],
                                             "K_s": ["normal", 1.0, 0.05]},
                   "n": 10000, "spec": {"overshoot": 0.5, "stable": true},
                   "seed": 0, "observers": ["fast", "slow"]}

A range may say ``"log": true`` (log-spaced). ``--scheduler tcp://host:8786`` runs on a Dask
cluster; a progress bar is drawn on standard error when it is a terminal.
"""
from __future__ import annotations

import json
import sys

import numpy as np

__all__ = ["add_tolerance_parsers", "read_spec"]

_KEYS = {"sweep": {"base", "axes", "observers"},
         "monte-carlo": {"base", "spread", "n", "spec", "seed", "observers"}}
_REQUIRED = {"sweep": {"axes"}, "monte-carlo": {"spread", "n", "spec"}}


def _axis(name, value):
    if isinstance(value, dict):
        extra = set(value) - {"start", "stop", "num", "log"}
        if extra or not {"start", "stop", "num"} <= set(value):
            raise ValueError(f"axes[{name!r}]: a range is {{'start', 'stop', 'num'[, 'log']}}, "
                             f"got keys {sorted(value)}")
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= 10_000:
            raise ValueError(f"axes[{name!r}]['num'] must be an integer in [1, 10000], got "
                             f"{num!r:.40}")
        start, stop = value["start"], value["stop"]
        for k, v in (("start", start), ("stop", stop)):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"axes[{name!r}][{k!r}] must be a number, got {v!r:.40}")
        if value.get("log", False):
            if not (start > 0 and stop > 0):
                raise ValueError(f"axes[{name!r}]: a log range needs start and stop > 0")
            return np.geomspace(start, stop, num)
        return np.linspace(start, stop, num)
    if not isinstance(value, list):
        raise ValueError(f"axes[{name!r}] must be a list of numbers or a range, got "
                         f"{value!r:.40}")
    return value


def read_spec(text: str, command: str) -> dict:
    """The keyword arguments of :func:`twomass.sweep` or :func:`twomass.monte_carlo` from a
    JSON text (module docstring); a ValueError naming the key otherwise.

    Parameters
    ----------
    text : str
        The file's content.
    command : {"sweep", "monte-carlo"}

    Returns
    -------
    dict
        ``base`` (a Scenario) and the other arguments.
    """
    from .scenario import Scenario

    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"the spec is not JSON: {exc}") from None
    if not isinstance(spec, dict):
        raise ValueError("the spec must be a JSON object")
    unknown = set(spec) - _KEYS[command]
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in a {command} spec; the keys are "
                         f"{sorted(_KEYS[command])}")
    missing = _REQUIRED[command] - set(spec)
    if missing:
        raise ValueError(f"a {command} spec needs {sorted(missing)}")
    base = spec.get("base", {})
    if not isinstance(base, dict):
        raise ValueError("'base' must be an object of Scenario fields")
    out = {"base": Scenario.from_dict(base)}
    if "observers" in spec:
        out["observers"] = tuple(spec["observers"]) if isinstance(spec["observers"], list) \
            else spec["observers"]
    if command == "sweep":
        if not isinstance(spec["axes"], dict):
            raise ValueError("'axes' must be an object: field -> values or range")
        out["axes"] = {k: _axis(k, v) for k, v in spec["axes"].items()}
    else:
        spread = spec["spread"]
        if not isinstance(spread, dict):
            raise ValueError("'spread' must be an object: field -> [distribution, a, b]")
        out["spread"] = {k: tuple(v) if isinstance(v, list) else v for k, v in spread.items()}
        out["n"], out["spec"] = spec["n"], spec["spec"]
        if "seed" in spec:
            out["seed"] = spec["seed"]
    return out


class _Bar:
    """A progress bar on standard error when it is a terminal (nothing otherwise)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.on = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, fraction: float) -> None:
        if self.on:
            n = int(40 * fraction)
            self.stream.write(f"\r[{'#' * n}{'.' * (40 - n)}] {100 * fraction:5.1f} %")
            self.stream.flush()

    def done(self) -> None:
        if self.on:
            self.stream.write("\n")


def _run(args, command: str) -> None:
    from . import tolerance

    try:
        with open(args.spec, encoding="utf-8") as f:
            text = f.read(1_000_001)
    except OSError as exc:
        raise ValueError(f"cannot read {args.spec!r}: {exc.strerror}") from None
    if len(text) > 1_000_000:
        raise ValueError("the spec file is over 1 MB")
    kwargs = read_spec(text, command)
    client = None if args.scheduler is None else tolerance.connect(args.scheduler,
                                                                   "--scheduler")
    bar = _Bar()
    try:
        if command == "sweep":
            ds = tolerance.sweep(client=client, progress=bar, **kwargs)
            bar.done()
            ds.to_netcdf(args.out)
            print(f"wrote {args.out}: {dict(ds.sizes)}")
        else:
            res = tolerance.monte_carlo(client=client, progress=bar, **kwargs)
            bar.done()
            with open(args.out, "w", encoding="utf-8") as f:
                json.dump(res.to_dict(), f, indent=1, allow_nan=False)
            for o in res.observers:
                lo, hi = res.interval[o]
                print(f"{o}: P(spec met) = {res.probability[o]:.4f} "
                      f"[{lo:.4f}, {hi:.4f}] ({res.met[o]} of {res.n})")
    finally:
        if client is not None:
            client.close()


def add_tolerance_parsers(sub) -> None:
    """Register ``sweep`` and ``monte-carlo``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of the ``twomass`` parser.

    Returns
    -------
    None
    """
    for command, out, helptext in (
            ("sweep", "FILE.nc", "an N-dimensional sweep of Scenario fields (netCDF out)"),
            ("monte-carlo", "FILE.json", "a Monte Carlo over tolerances (JSON out)")):
        p = sub.add_parser(command, help=helptext)
        p.add_argument("spec", help="JSON spec (see twomass.tolerance_cli)")
        p.add_argument("--out", required=True, metavar=out)
        p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="a Dask scheduler (tcp://host:8786); default this machine")
        p.set_defaults(run=lambda args, command=command: _run(args, command))
