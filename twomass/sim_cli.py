"""``twomass simulate``: one nonlinear simulation from the command line."""
from __future__ import annotations

import csv
import json
import math
from dataclasses import fields

__all__ = ["add_simulate_parser", "json_safe"]

_CHANNELS = ("t", "omega_ref", "omega_M", "omega_L", "T_M", "T_s", "T_L", "d_hat")


def json_safe(value):
    """Replace non-finite floats by None (JSON has no inf or nan).

    Parameters
    ----------
    value : object
        A float, dict, list or anything else.

    Returns
    -------
    object
        The same structure with ``inf``/``nan`` floats as ``None``.
    """
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def _limit(text: str) -> float:
    import argparse

    if text.lower() in ("off", "inf", "none"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or 'off': {text!r}") from None
    if math.isnan(value):
        raise argparse.ArgumentTypeError("must not be nan")
    return value


def add_simulate_parser(sub, finite_float) -> None:
    """Register the ``simulate`` sub-command.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The sub-parsers of the ``twomass`` parser.
    finite_float : callable
        Argument type that accepts finite floats only.

    Returns
    -------
    None
    """
    from .scenario import CHOICES, OPTIONAL, Scenario

    p = sub.add_parser("simulate", help="run one nonlinear simulation")
    for f in fields(Scenario):
        flag = "--" + f.name.replace("_", "-")
        if f.name in CHOICES:
            p.add_argument(flag, choices=CHOICES[f.name], default=f.default)
        elif f.name == "anti_windup":
            p.add_argument(flag, action="store_true", help="back-calculation anti-windup")
        elif f.name == "torque_limit":
            p.add_argument(flag, type=_limit, default=f.default, help="limit, or 'off'")
        else:
            p.add_argument(flag, type=finite_float, default=f.default,
                           help="default: from the design" if f.name in OPTIONAL else None)
    p.add_argument("--n-points", type=int, default=2001, help="output samples")
    p.add_argument("--csv", metavar="FILE", help="write the time responses as CSV")
    p.add_argument("--json", action="store_true", help="print scenario and metrics as JSON")
    p.set_defaults(run=_run)


def _run(args) -> None:
    from .scenario import Scenario
    from .simulate import simulate

    scenario = Scenario(**{f.name: getattr(args, f.name) for f in fields(Scenario)})
    result = simulate(scenario, n_points=args.n_points)
    if args.csv:
        try:
            with open(args.csv, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(_CHANNELS)
                cols = [getattr(result, c) for c in _CHANNELS]
                for row in zip(*cols):
                    w.writerow([repr(float(v)) for v in row])
        except OSError as exc:
            raise ValueError(f"cannot write {args.csv}: {exc.strerror}") from None
    if args.json:
        print(json.dumps(json_safe({"scenario": scenario.to_dict(), "metrics": result.metrics})))
    else:
        for key, value in result.metrics.items():
            print(f"{key:<20} {value}")
