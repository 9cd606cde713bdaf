"""Example measurements shipped with twomass, made from stated "true" plants.

The files in ``twomass/data/`` are written by :func:`write_examples` (run
``python -m twomass.examples DIR`` to make them again; a test checks that the shipped files are
what this module writes, byte for byte). Each starts with ``#`` comment lines that state the
true plant. What each adds to the model of :mod:`twomass.identify`:

``frf_mill.csv``
    A rolling-mill stand (J_M = 0.5, J_L = 1.5 kg m², K_s = 10⁴ N m/rad, c_s = 2 N m s/rad:
    ω_a = 13.0 Hz, ω_r = 26.0 Hz), measured by a swept sine from 1 to 400 Hz (240 log-spaced
    points) with a 1 ms delay, a second mode (anti-resonance 140 Hz, resonance 170 Hz,
    damping 0.02), complex noise at 30 dB SNR and a coherence that falls off at both ends.
``trace_mill.csv``
    The same stand without its second mode, as a time trace: 16 s at 500 Hz of a PRBS torque
    (±20 N m, 4 ms bits) on top of a weak proportional speed loop, the torque applied one
    sample late (the file logs the torque reference), ω_M recorded with white noise
    (0.05 rad/s RMS). Read through Welch's method
    its delay is about 3 ms: the sample of delay (2 ms) plus half a sample of the torque's hold.
``frf_paper.csv``
    The paper's normalized plant (J_M + J_L = 1, K_s = 1, R0 = 2; eqs. 1-2) with c_s = 0.01,
    0.1 to 10 ω_r, 200 points, 30 dB SNR, no delay and no coherence column.

Examples
--------
>>> from twomass.examples import EXAMPLES, example_path
>>> sorted(EXAMPLES)
['frf_mill.csv', 'frf_paper.csv', 'trace_mill.csv']
>>> example_path("frf_paper.csv").name
'frf_paper.csv'
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .identification import model_response
from .plant import TwoMassPlant

__all__ = ["EXAMPLES", "Example", "example_path", "write_examples"]

_DATA = Path(__file__).with_name("data")


@dataclass(frozen=True)
class Example:
    """A shipped measurement and the true plant it was made from."""

    plant: TwoMassPlant
    delay: float
    summary: str


EXAMPLES = {
    "frf_mill.csv": Example(TwoMassPlant(0.5, 1.5, 1e4, c_s=2.0), 1e-3,
                            "rolling-mill stand, swept sine: delay 1 ms, second mode at "
                            "170 Hz, 30 dB SNR, coherence"),
    "trace_mill.csv": Example(TwoMassPlant(0.5, 1.5, 1e4, c_s=2.0), 3e-3,
                              "rolling-mill stand, PRBS time trace at 500 Hz (16 s)"),
    "frf_paper.csv": Example(TwoMassPlant(1 / 3, 2 / 3, 1.0, c_s=0.01), 0.0,
                             "the paper's normalized plant, R0 = 2: 30 dB SNR"),
}


def example_path(name: str) -> Path:
    """The path of a shipped example.

    Parameters
    ----------
    name : str
        One of :data:`EXAMPLES` (a file name).

    Returns
    -------
    pathlib.Path
        In the installed package's ``data`` directory.

    Raises
    ------
    ValueError
        For a name that is not an example.
    """
    if name not in EXAMPLES:
        raise ValueError(f"no example {name!r}; there are {', '.join(sorted(EXAMPLES))}")
    return _DATA / name


def _header(name: str) -> list[str]:
    e = EXAMPLES[name]
    p = e.plant
    return [f"# twomass example {name}: {e.summary}",
            f"# true plant: J_M={p.J_M:.6g} J_L={p.J_L:.6g} K_s={p.K_s:.6g} c_s={p.c_s:.6g} "
            f"delay={e.delay:.6g} (written by python -m twomass.examples)"]


def _noise(rng, n, snr_db):
    return (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / math.sqrt(2) \
        * 10 ** (-snr_db / 20)


def _second_mode(w, f_zero=140.0, f_pole=170.0, zeta=0.02):
    """An anti-resonance / resonance pair of unit gain at low frequency (outside the model)."""
    s = 1j * w
    wz, wp = 2 * math.pi * f_zero, 2 * math.pi * f_pole
    return ((s / wz) ** 2 + 2 * zeta * s / wz + 1) / ((s / wp) ** 2 + 2 * zeta * s / wp + 1)


def _frf_lines(w, h, coherence=None) -> list[str]:
    cols = "frequency_hz,magnitude_db,phase_deg" + (",coherence" if coherence is not None else "")
    out = [cols]
    phase = np.degrees(np.unwrap(np.angle(h)))
    for k in range(len(w)):
        row = [f"{w[k] / (2 * math.pi):.6f}", f"{20 * math.log10(abs(h[k])):.4f}",
               f"{phase[k]:.3f}"]
        if coherence is not None:
            row.append(f"{coherence[k]:.4f}")
        out.append(",".join(row))
    return out


def _mill_frf() -> list[str]:
    e = EXAMPLES["frf_mill.csv"]
    p = e.plant
    rng = np.random.default_rng(20261217)
    w = 2 * math.pi * np.logspace(0, math.log10(400), 240)
    f = w / (2 * math.pi)
    # coherence: 0.98 mid-band, falling at the ends (torque too small for the speed at low f,
    # speed too small for its sensor at high f)
    coh = 0.98 / (1 + (2.0 / f) ** 2) / (1 + (f / 250.0) ** 4)
    # noise of the log response as the coherence says: sd ∝ sqrt((1-γ²)/γ²), 30 dB mid-band
    sd = np.sqrt((1 - coh) / coh) / math.sqrt((1 - 0.98) / 0.98)
    g = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s, e.delay) * _second_mode(w)
    h = g * (1 + sd * _noise(rng, len(w), 30.0))
    return _header("frf_mill.csv") + _frf_lines(w, h, coh)


def _paper_frf() -> list[str]:
    e = EXAMPLES["frf_paper.csv"]
    p = e.plant
    rng = np.random.default_rng(2)
    w = p.omega_r * np.logspace(-1, 1, 200)
    h = model_response(w, p.J_M, p.J_L, p.K_s, p.c_s) * (1 + _noise(rng, len(w), 30.0))
    return _header("frf_paper.csv") + _frf_lines(w, h)


def _mill_trace() -> list[str]:
    from scipy.signal import cont2discrete

    p = EXAMPLES["trace_mill.csv"].plant
    T, n = 2e-3, 8000
    A, B = p.state_space()
    Ad, Bd, *_ = cont2discrete((A, B[:, :1], np.eye(3), np.zeros((3, 1))), T, method="zoh")
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2, n // 2 + 1) * 2 - 1.0
    prbs = 20.0 * np.repeat(bits, 2)[:n]
    kp = 2 * math.pi * 1.0 * p.J_total          # ~1 Hz speed loop: keeps ω_M from drifting
    x = np.zeros(3)
    applied = 0.0
    t = np.arange(n) * T
    torque, speed = np.empty(n), np.empty(n)
    for k in range(n):
        speed[k] = x[0]
        torque[k] = prbs[k] - kp * x[0]          # the torque reference the drive logs
        x = Ad @ x + Bd[:, 0] * applied          # held over the sample: what acts
        applied = torque[k]                      # from the next sample: one sample of delay
    speed = speed + 0.05 * rng.standard_normal(n)
    out = _header("trace_mill.csv") + ["t,T_M,omega_M"]
    out += [f"{t[k]:.3f},{torque[k]:.4f},{speed[k]:.5f}" for k in range(n)]
    return out


_MAKERS = {"frf_mill.csv": _mill_frf, "trace_mill.csv": _mill_trace,
           "frf_paper.csv": _paper_frf}


def example_text(name: str) -> str:
    """What :func:`write_examples` writes for one example.

    Parameters
    ----------
    name : str
        One of :data:`EXAMPLES`.

    Returns
    -------
    str
        The file's text (the same on every run: fixed seeds).
    """
    return "\n".join(_MAKERS[name]()) + "\n"


def write_examples(directory) -> list[Path]:
    """Write every example into a directory.

    Parameters
    ----------
    directory : str or os.PathLike
        Made if missing.

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in EXAMPLES:
        path = d / name
        path.write_text(example_text(name), encoding="utf-8")
        paths.append(path)
    return paths


if __name__ == "__main__":  # pragma: no cover
    for path in write_examples(sys.argv[1] if len(sys.argv) > 1 else _DATA):
        print(path)
