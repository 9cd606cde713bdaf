"""Command line: ``twomass design`` and ``twomass simulate``."""
from __future__ import annotations

import argparse
import json
import sys

from ._validate import check_range, parse_number

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _poles(p) -> list:
    return [[float(z.real), float(z.imag)] for z in p]


def design_report(inertia_ratio: float, J_total: float = 1.0, K_s: float = 1.0,
                  slow_r: float | None = None, *, fast_H: float | None = None,
                  indices=None) -> dict:
    """The JSON-ready design of both observers for one plant.

    Parameters
    ----------
    inertia_ratio, J_total, K_s : float
        Nominal plant (see :meth:`TwoMassPlant.normalized`).
    slow_r : float, optional
        Slow observer's r (default p).
    fast_H : float, optional
        Fixed resonance ratio of the fast design (default: from the indices).
    indices : sequence of 3 floats, optional
        Target (γ_1, γ_2, γ_3) of both designs (default Manabe's 2.5, 2, 2).

    Returns
    -------
    dict
        ``{"plant": {...}, "fast": {...}, "slow": {...}}``; poles and γ's are
        of the nominal closed loop (ideal fast observer, eq. 15; slow, eq. 30).
    """
    from .design import design_fast, design_slow
    from .plant import TwoMassPlant

    plant = TwoMassPlant.normalized(inertia_ratio, J_total, K_s)
    fast = design_fast(plant, indices=indices, H=fast_H)
    slow = design_slow(plant, r=slow_r, indices=indices)
    return {
        "plant": {"J_M": plant.J_M, "J_L": plant.J_L, "K_s": plant.K_s,
                  "inertia_ratio": plant.inertia_ratio, "omega_a": plant.omega_a,
                  "omega_r": plant.omega_r, "resonance_ratio": plant.resonance_ratio},
        "fast": {"K": fast.K, "H": fast.H, "R": fast.R, "Kp": fast.Kp, "KI": fast.KI,
                 "tau": fast.tau, "gamma": [float(g) for g in fast.gamma],
                 "poles": _poles(fast.poles)},
        "slow": {"omega_o": float(slow.omega_o), "omega_c": float(slow.omega_c),
                 "Kp": float(slow.Kp), "KI": float(slow.KI), "r": float(slow.r),
                 "tau": slow.tau, "gamma": [float(g) for g in slow.gamma],
                 "poles": _poles(slow.poles)},
    }


def _table(report: dict) -> str:
    lines = []
    for section in ("plant", "fast", "slow"):
        lines.append(f"[{section}]")
        for key, value in report[section].items():
            if key == "poles":
                value = ", ".join(f"{re:.6g}{im:+.6g}j" for re, im in value)
            elif key == "gamma":
                value = ", ".join(f"{g:.6g}" for g in value)
            else:
                value = f"{value:.10g}"
            lines.append(f"  {key:<16} {value}")
    return "\n".join(lines)


def _field_type(name: str):
    """The argparse type of the Scenario field ``name``.

    ASCII number text only (:func:`twomass._validate.parse_number`), within the field's
    :data:`~twomass.scenario.BOUNDS` (``torque_limit`` also ``inf``); otherwise argparse's
    one-line error, which names the option, with Scenario's own message.
    """
    from .scenario import BOUNDS

    lo, hi = BOUNDS[name]
    allow_inf = name == "torque_limit"

    def parse(text: str) -> float:
        try:
            return check_range(name, parse_number(text, name, allow_inf=allow_inf), lo, hi,
                               allow_inf=allow_inf)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name
    return parse


def _range_help(name: str, text: str) -> str:
    from .scenario import BOUNDS

    return f"{text}, in [{BOUNDS[name][0]:g}, {BOUNDS[name][1]:g}]"


def _positive_number(name: str):
    def parse(text: str) -> float:
        try:
            value = parse_number(text, name)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return value
    return parse


def _identify(args) -> None:
    """``twomass identify FILE``: the fit as a table or JSON (:meth:`Identification.to_dict`)."""
    from .identification import PARAMETERS, identify

    fit = identify(args.file, delay=not args.no_delay, band=args.band)
    report = fit.to_dict()
    if args.json:
        print(json.dumps(report, allow_nan=False))
        return
    units = {"J_M": "kg m^2", "J_L": "kg m^2", "K_s": "N m/rad", "c_s": "N m s/rad", "delay": "s"}
    lines = [f"{'parameter':<10}{'value':>14}{'95 % interval':>32}  unit"]
    for name in PARAMETERS:
        lo, hi = report["ci"][name]
        lines.append(f"{name:<10}{report[name]:>14.6g}{f'{lo:.6g} .. {hi:.6g}':>32}  {units[name]}")
    lo, hi = report["band_hz"]
    lines.append(f"fit: {report['points']} points, {lo:.4g} to {hi:.4g} Hz, "
                 f"NRMSE {report['nrmse_db']:.1f} dB; ω_a = {report['omega_a']:.5g} rad/s, "
                 f"ω_r = {report['omega_r']:.5g} rad/s")
    print("\n".join(lines))


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="twomass", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    d = sub.add_parser("design", help="design both observers for one plant")
    for flag, name, default, text in (
            ("--inertia-ratio", "inertia_ratio", None, "R0 = J_L/J_M"),
            ("--J-total", "J_total", 1.0, "J_M + J_L"),
            ("--K-s", "K_s", 1.0, "shaft stiffness"),
            ("--slow-r", "slow_r", None, "slow observer r (default p)"),
            ("--fast-H", "fast_H", None,
             "fixed resonance ratio H of the fast design (default: from the indices)")):
        d.add_argument(flag, type=_field_type(name), default=default,
                       required=name == "inertia_ratio", help=_range_help(name, text))
    for i, g in enumerate((2.5, 2.0, 2.0), start=1):
        d.add_argument(f"--gamma{i}", type=_field_type(f"gamma{i}"), default=g,
                       help=_range_help(f"gamma{i}", f"target stability index γ_{i} "
                                                     f"(default {g:g})"))
    d.add_argument("--json", action="store_true", help="print JSON")
    w = sub.add_parser("warmup", help="compile the simulation kernels into numba's cache")
    w.set_defaults(run=lambda args: print(f"kernels ready in {__import__('twomass').warmup():.1f} s"))
    i = sub.add_parser("identify", help="identify J_M, J_L, K_s, c_s and a delay from a "
                                        "measured frequency response or time trace (CSV)")
    i.add_argument("file", help="CSV: frequency_hz, magnitude_db, phase_deg[, coherence] or "
                                "t, T_M, omega_M")
    i.add_argument("--no-delay", action="store_true", help="fit no delay (τ = 0)")
    i.add_argument("--band", nargs=2, type=_positive_number("--band"), metavar=("LO", "HI"),
                   help="fit only between these frequencies (Hz)")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(run=_identify)
    try:
        from .sim_cli import add_simulate_parser
    except ImportError:  # pragma: no cover - simulation not installed
        pass
    else:
        add_simulate_parser(sub, _field_type)
    from .tolerance_cli import add_tolerance_parsers

    add_tolerance_parsers(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``twomass`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code: 0 on success, 2 on bad arguments.
    """
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "design":
            report = design_report(args.inertia_ratio, args.J_total, args.K_s, args.slow_r,
                                   fast_H=args.fast_H,
                                   indices=(args.gamma1, args.gamma2, args.gamma3))
            try:
                json.dumps(report, allow_nan=False)
            except ValueError:
                raise ValueError("the design is not finite for this plant (too extreme)") from None
            print(json.dumps(report) if args.json else _table(report))
        else:
            args.run(args)
    except ValueError as exc:
        parser.exit(2, f"twomass {args.command}: error: {exc}\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
