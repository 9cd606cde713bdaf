"""A measured frequency response of a drive: T_M -> ω_M, read from a CSV file or a test trace.

Two kinds of file are read (:func:`read_measurement`), told apart by their header row:

* a **frequency response**: columns ``frequency_hz, magnitude_db, phase_deg`` and optionally
  ``coherence`` (0 to 1). The magnitude is |ω_M / T_M| in (rad/s)/(N m) expressed in dB.
* a **time trace**: columns ``t, T_M, omega_M`` (s, N m, rad/s), sampled at a constant rate,
  from any excitation (chirp, PRBS, noise). Its frequency response is estimated with Welch's
  method (:func:`response_from_trace`): H₁ = S_Tω / S_TT with the coherence
  |S_Tω|² / (S_TT S_ωω) [1]_, [2]_.

Units: a column's unit is the suffix of its name (``frequency_hz`` or ``frequency_rad_s``;
``magnitude_db`` or ``magnitude_abs``; ``phase_deg`` or ``phase_rad``; ``omega_M_rad_s`` or
``omega_M_rpm``; ``t_s``, ``t_ms``; ``T_M_Nm``), or written in brackets (``frequency [Hz]``).
A name without a unit has the documented default: Hz, dB, degrees, s, N m, rad/s. Lines that
start with ``#`` are comments. Names are matched without regard to case.

Every refusal is an :class:`MeasurementError` (a ``ValueError``) whose message and attributes
name the line and the column.

References
----------
.. [1] J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
       4th ed., Wiley, 2010, sec. 9.1 (the H₁ estimate and its coherence) and eq. (9.52)
       (the variance of a frequency-response estimate, (1 - γ²) / (2 n_d γ²)).
.. [2] P. D. Welch, "The use of fast Fourier transform for the estimation of power spectra",
       IEEE Trans. Audio Electroacoust. 15(2), 1967 (``scipy.signal.csd``, ``welch``).
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass

import numpy as np

from ._validate import parse_number

__all__ = ["FrequencyResponse", "MeasurementError", "read_measurement", "response_from_trace",
           "MAX_BYTES", "MIN_POINTS", "FRF_COLUMNS", "TRACE_COLUMNS"]

#: Largest file read (bytes): a 60,000-row trace or a 30,000-line response.
MAX_BYTES = 2_000_000
#: Fewest frequencies (or, for a trace, samples per Welch segment / 10) a fit accepts.
MIN_POINTS = 20
#: Column -> (unit suffix -> factor to SI) of a frequency response; the first unit is the default.
FRF_COLUMNS = {
    "frequency": {"hz": 2 * math.pi, "rad_s": 1.0},
    "magnitude": {"db": None, "abs": 1.0},
    "phase": {"deg": math.pi / 180, "rad": 1.0},
    "coherence": {"": 1.0},
}
#: ... of a time trace.
TRACE_COLUMNS = {
    "t": {"s": 1.0, "ms": 1e-3},
    "t_m": {"nm": 1.0},
    "omega_m": {"rad_s": 1.0, "rpm": 2 * math.pi / 60},
}
_REQUIRED = {"frf": ("frequency", "magnitude", "phase"), "trace": ("t", "t_m", "omega_m")}
_SHOWN = {"frequency": "frequency_hz", "magnitude": "magnitude_db", "phase": "phase_deg",
          "coherence": "coherence", "t": "t", "t_m": "T_M", "omega_m": "omega_M"}
_UNIT_ALIASES = {"rad/s": "rad_s", "n m": "nm", "n·m": "nm", "n*m": "nm", "1/min": "rpm",
                 "": ""}
#: Longest column name and longest data line read (characters).
_MAX_NAME, _MAX_LINE = 60, 1000
_KINDS_TEXT = ("a frequency response has the columns frequency_hz, magnitude_db, phase_deg "
               "(and optionally coherence); a time trace has t, T_M, omega_M")
#: Uniform sampling of a trace: every step within this fraction of the median step.
SAMPLING_TOLERANCE = 1e-3


class MeasurementError(ValueError):
    """A measurement file or array that cannot be used; the message names where.

    Attributes
    ----------
    line : int or None
        The file's line (1 = the header), if one is to blame.
    column : str or None
        The column's name as written in the file, if one is to blame.
    """

    def __init__(self, message: str, line: int | None = None, column: str | None = None):
        where = ", ".join(p for p in (f"line {line}" if line else "",
                                      f"column {column}" if column else "") if p)
        super().__init__(f"{where}: {message}" if where else message)
        self.line, self.column = line, column


@dataclass(frozen=True)
class FrequencyResponse:
    """Measured T_M -> ω_M frequency response.

    Parameters
    ----------
    omega : numpy.ndarray
        Frequencies (rad/s), > 0, strictly increasing.
    response : numpy.ndarray
        Complex ω_M / T_M ((rad/s)/(N m)) at ``omega``.
    coherence : numpy.ndarray or None
        γ² in [0, 1] at ``omega``, if measured.
    source : str
        ``"frf"`` (a response as given) or ``"trace"`` (estimated from a time trace).
    name : str
        What it was read from (a file name), for captions.
    """

    omega: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None = None
    source: str = "frf"
    name: str = ""

    def __post_init__(self):
        w = np.asarray(self.omega, dtype=float)
        h = np.asarray(self.response, dtype=complex)
        if w.ndim != 1 or h.shape != w.shape:
            raise MeasurementError(f"omega and response must be 1-D of one length, got "
                                   f"{w.shape} and {h.shape}")
        object.__setattr__(self, "omega", w)
        object.__setattr__(self, "response", h)
        if self.coherence is not None:
            object.__setattr__(self, "coherence", np.asarray(self.coherence, dtype=float))
        _check_response(w, h, self.coherence)

    def __len__(self) -> int:
        return len(self.omega)

    @property
    def weights(self) -> np.ndarray:
        """Least-squares weights of the log response: √(γ²/(1-γ²)), the inverse standard
        deviation of ln H up to a common factor (Bendat & Piersol eq. 9.52 [1]_); ones
        without coherence. γ² is clipped to [0.001, 0.999]."""
        if self.coherence is None:
            return np.ones(len(self))
        g = np.clip(self.coherence, 1e-3, 0.999)
        return np.sqrt(g / (1.0 - g))

    def frd(self):
        """The response as python-control data.

        Returns
        -------
        control.FrequencyResponseData
            Frequencies in rad/s.
        """
        import control

        return control.frd(self.response, self.omega)

    def to_csv(self) -> str:
        """The response as a frequency-response CSV.

        Returns
        -------
        str
            ``frequency_hz, magnitude_db, phase_deg`` (and ``coherence``), 10 digits:
            :func:`read_measurement` reads it back.
        """
        cols = ["frequency_hz", "magnitude_db", "phase_deg"]
        phase = np.degrees(np.unwrap(np.angle(self.response)))
        rows = [self.omega / (2 * math.pi), 20 * np.log10(np.abs(self.response)), phase]
        if self.coherence is not None:
            cols.append("coherence")
            rows.append(self.coherence)
        out = [",".join(cols)]
        out += [",".join(f"{v:.10g}" for v in r) for r in zip(*rows)]
        return "\n".join(out) + "\n"


def _check_response(w, h, coherence) -> None:
    if len(w) < MIN_POINTS:
        raise MeasurementError(f"{len(w)} frequencies: a fit needs at least {MIN_POINTS}")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(h))):
        raise MeasurementError("frequencies and response must be finite (no NaN)")
    if not np.all(w > 0):
        raise MeasurementError("frequencies must be > 0")
    if not np.all(np.diff(w) > 0):
        k = int(np.argmax(np.diff(w) <= 0)) + 1
        raise MeasurementError(f"frequencies must increase: {w[k]:g} rad/s after {w[k - 1]:g}")
    if not np.all(np.abs(h) > 0):
        raise MeasurementError("the response must not be 0 (-inf dB)")
    if coherence is not None:
        c = np.asarray(coherence)
        if c.shape != w.shape or not np.all((c >= 0) & (c <= 1)):
            raise MeasurementError("coherence must be in [0, 1] at every frequency")


def _column_key(raw: str, line: int):
    """(column, SI factor or None for dB) of a header name, or a MeasurementError."""
    text = raw.strip().lower()
    if len(text) > _MAX_NAME:
        raise MeasurementError(f"a column name of {len(text)} characters (at most {_MAX_NAME})",
                               line)
    # "name [unit]" or "name (unit)": the last bracket pair at the end (no regular expression:
    # a long name could make one backtrack)
    k = max(text.rfind("["), text.rfind("(")) if text.endswith(("]", ")")) else -1
    if k > 0:
        base, unit = text[:k].strip(), text[k + 1:-1].strip()
        unit = _UNIT_ALIASES.get(unit, unit.replace("/", "_").replace(" ", ""))
        candidates = [(base, unit)]
    else:
        candidates = [(text, "")]
        for table in (FRF_COLUMNS, TRACE_COLUMNS):
            for col, units in table.items():
                for unit in units:
                    if unit and text == f"{col}_{unit}":
                        candidates.insert(0, (col, unit))
    for col, unit in candidates:
        for table in (FRF_COLUMNS, TRACE_COLUMNS):
            if col in table:
                units = table[col]
                if unit == "":
                    return col, next(iter(units.values()))
                if unit in units:
                    return col, units[unit]
                raise MeasurementError(f"unit {unit!r} of {col!r} is not one of "
                                       f"{', '.join(u for u in units if u) or 'none'}",
                                       line, raw.strip()[:40])
    raise MeasurementError(f"extra column {raw.strip()[:40]!r}: {_KINDS_TEXT}", line,
                           raw.strip()[:40])


def _decode(data) -> tuple[str, str]:
    """(text, name) of a path, bytes or text; refuses large and binary files."""
    name = ""
    if isinstance(data, (str, os.PathLike)) and not (isinstance(data, str) and "\n" in data):
        name = os.path.basename(os.fspath(data))
        try:
            size = os.path.getsize(data)
        except OSError as exc:
            raise MeasurementError(f"cannot read {os.fspath(data)!r}: {exc.strerror}") from None
        if size > MAX_BYTES:
            raise MeasurementError(f"the file is {size / 1e6:.1f} MB, more than the "
                                   f"{MAX_BYTES / 1e6:g} MB a measurement may have")
        with open(data, "rb") as f:
            data = f.read()
    if isinstance(data, str):
        data = data.encode()
    if not isinstance(data, (bytes, bytearray)):
        raise MeasurementError(f"a measurement is a path, bytes or arrays, not "
                               f"{type(data).__name__}")
    if len(data) > MAX_BYTES:
        raise MeasurementError(f"the file is {len(data) / 1e6:.1f} MB, more than the "
                               f"{MAX_BYTES / 1e6:g} MB a measurement may have")
    if b"\x00" in data[:4096]:
        raise MeasurementError("not a CSV file (it is binary)")
    try:
        text = bytes(data).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MeasurementError(f"not a CSV file (not UTF-8 text at byte {exc.start})") from None
    return text, name


def _table(text: str) -> tuple[str, dict, list[tuple[int, list[str]]]]:
    """(kind, column -> (index, factor, name as written), numbered rows)."""
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines())]
    body = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise MeasurementError("the file is empty: " + _KINDS_TEXT)
    for i, ln in body[1:]:
        if len(ln) > _MAX_LINE:
            raise MeasurementError(f"a line of {len(ln)} characters (at most {_MAX_LINE}): "
                                   "not a row of numbers", i)
    header_line, header_text = body[0]
    delimiter = ";" if header_text.count(";") > header_text.count(",") else ","
    header = next(csv.reader([header_text], delimiter=delimiter))
    for raw in header:
        if len(raw.strip()) > _MAX_NAME:
            raise MeasurementError(f"a column name of {len(raw.strip())} characters (at most "
                                   f"{_MAX_NAME}): not a measurement CSV; " + _KINDS_TEXT,
                                   header_line)
    keys = []                               # each cell's (column, factor), or why not
    for raw in header:
        try:
            keys.append(_column_key(raw, header_line))
        except MeasurementError as exc:
            keys.append(exc)
    if all(isinstance(k, MeasurementError) for k in keys):
        shown = header_text.strip()
        shown = shown if len(shown) <= 60 else shown[:55] + "..."
        raise MeasurementError(f"not a measurement CSV: its header {shown!r} names no known "
                               "column; " + _KINDS_TEXT, header_line)
    cols = {}
    for k, (raw, key) in enumerate(zip(header, keys)):
        if isinstance(key, MeasurementError):
            raise key
        col, factor = key
        if col in cols:
            raise MeasurementError(f"{col!r} is given twice", header_line, raw.strip()[:40])
        cols[col] = (k, factor, raw.strip())
    kind = _kind(cols, header_line, f" (the header has {', '.join(h.strip() for h in header)})")
    rows = [(i, r) for (i, r) in zip((i for i, _ in body[1:]),
                                     csv.reader([ln for _, ln in body[1:]], delimiter=delimiter))]
    return kind, cols, rows


def _kind(cols: dict, line, has: str = "") -> str:
    """"frf" or "trace" from the columns (column -> (index, factor, name as written)); an extra
    or a missing column is refused (``has``: what the source holds, for the message)."""
    kind = "frf" if "frequency" in cols else "trace" if "t" in cols else None
    if kind is None:
        raise MeasurementError("the header names neither a frequency nor a time column: "
                               + _KINDS_TEXT, line)
    allowed = FRF_COLUMNS if kind == "frf" else TRACE_COLUMNS
    for col, (_, _, raw) in cols.items():
        if col not in allowed:
            raise MeasurementError(f"extra column {raw!r}: " + _KINDS_TEXT, line, raw)
    missing = [_SHOWN[c] for c in _REQUIRED[kind] if c not in cols]
    if missing:
        raise MeasurementError(f"missing column{'s' * (len(missing) > 1)} "
                               f"{', '.join(missing)}{has}", line)
    return kind


def _columns(cols, rows) -> dict[str, np.ndarray]:
    """Each column as floats; a bad cell raises naming its line and column."""
    n = len(cols)
    out = {c: np.empty(len(rows)) for c in cols}
    for j, (line, cells) in enumerate(rows):
        if len(cells) != n and not (len(cells) > n and not any(c.strip() for c in cells[n:])):
            raise MeasurementError(f"{len(cells)} values where the header has {n} columns",
                                   line)
        for col, (k, _, raw) in cols.items():
            cell = cells[k] if k < len(cells) else ""
            try:
                out[col][j] = parse_number(cell, "value")
            except ValueError:
                shown = cell.strip()[:30]
                what = "an empty cell" if not shown else f"{shown!r}"
                raise MeasurementError(f"{what} is not a finite number", line, raw) from None
    return out


def _increasing(values, rows, raw, unit_text) -> None:
    d = np.diff(values)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        same = "repeats" if d[k - 1] == 0 else "is below"
        raise MeasurementError(f"{values[k]:g} {unit_text} {same} the line before "
                               f"({values[k - 1]:g}): the values must increase", rows[k][0], raw)


def read_measurement(source, *, name: str = "") -> FrequencyResponse:
    """Read a frequency-response or time-trace CSV into a :class:`FrequencyResponse`.

    Parameters
    ----------
    source : str, os.PathLike, bytes or mapping
        A path, the file's bytes (or its text with newlines), or a mapping of column name ->
        array with the file's column names (e.g. ``{"frequency_hz": f, "magnitude_db": m,
        "phase_deg": p}``).
    name : str, optional
        Shown in captions (default the file's name).

    Returns
    -------
    FrequencyResponse
        For a time trace, the Welch estimate of :func:`response_from_trace`.

    Raises
    ------
    MeasurementError
        Naming the line and column: not a CSV, a missing, extra or unknown column, a cell that
        is not a finite number, non-increasing or repeated frequencies or times, fewer than
        :data:`MIN_POINTS` rows, a file over :data:`MAX_BYTES`.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.logspace(-1, 1, 30)
    >>> fr = read_measurement({"frequency_hz": f, "magnitude_db": -20 * np.log10(2 * np.pi * f),
    ...                        "phase_deg": np.full(30, -90.0)})
    >>> round(float(abs(fr.response[0] * fr.omega[0])), 12)   # 1 / (J s) with J = 1
    1.0
    """
    if isinstance(source, dict):
        cols, data = {}, {}
        for k, (raw, values) in enumerate(source.items()):
            col, factor = _column_key(str(raw), 1)
            cols[col] = (k, factor, str(raw))
            data[col] = np.asarray(values, dtype=float).ravel()
        lengths = {len(v) for v in data.values()}
        if len(lengths) > 1:
            raise MeasurementError(f"the columns have different lengths {sorted(lengths)}")
        kind = _kind(cols, None)
        n = lengths.pop() if lengths else 0
        rows = [(j + 2, []) for j in range(n)]
        for col, v in data.items():
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                raise MeasurementError(f"{v[bad[0]]} is not a finite number",
                                       int(bad[0]) + 2, cols[col][2])
    else:
        text, file_name = _decode(source)
        name = name or file_name
        kind, cols, rows = _table(text)
        data = _columns(cols, rows)
    n_rows = len(rows)
    if kind == "frf":
        if n_rows < MIN_POINTS:
            raise MeasurementError(f"{n_rows} frequencies: a fit needs at least {MIN_POINTS}")
        _, f_factor, f_raw = cols["frequency"]
        _increasing(data["frequency"], rows, f_raw, "Hz" if f_factor != 1.0 else "rad/s")
        if data["frequency"][0] <= 0:
            raise MeasurementError("frequencies must be > 0", rows[0][0], f_raw)
        omega = data["frequency"] * f_factor
        _, m_factor, m_raw = cols["magnitude"]
        mag = 10.0 ** (data["magnitude"] / 20.0) if m_factor is None else data["magnitude"]
        bad = np.flatnonzero(~(mag > 0) | ~np.isfinite(mag))
        if bad.size:
            raise MeasurementError("the magnitude must be > 0 and finite", rows[bad[0]][0], m_raw)
        phase = data["phase"] * cols["phase"][1]
        coherence = None
        if "coherence" in cols:
            coherence = data["coherence"]
            bad = np.flatnonzero((coherence < 0) | (coherence > 1))
            if bad.size:
                raise MeasurementError(f"coherence {coherence[bad[0]]:g} is not in [0, 1]",
                                       rows[bad[0]][0], cols["coherence"][2])
        return FrequencyResponse(omega, mag * np.exp(1j * phase), coherence, "frf", name)
    t = data["t"] * cols["t"][1]
    _increasing(t, rows, cols["t"][2], "s")
    dt = np.diff(t)
    step = float(np.median(dt)) if dt.size else 0.0
    bad = np.flatnonzero(np.abs(dt - step) > SAMPLING_TOLERANCE * step)
    if bad.size:
        k = int(bad[0]) + 1
        raise MeasurementError(f"the sampling is not uniform: a step of {dt[k - 1]:.6g} s where "
                               f"the median step is {step:.6g} s", rows[k][0], cols["t"][2])
    torque = data["t_m"] * cols["t_m"][1]
    speed = data["omega_m"] * cols["omega_m"][1]
    return response_from_trace(t, torque, speed, name=name)


def response_from_trace(t, torque, speed, *, segments: int = 8, per_decade: int = 40,
                        name: str = "") -> FrequencyResponse:
    """Estimate T_M -> ω_M from a time trace with Welch's method.

    Parameters
    ----------
    t : array_like
        Sample times (s), uniformly spaced.
    torque, speed : array_like
        Motor torque T_M (N m) and motor speed ω_M (rad/s) at ``t``.
    segments : int, optional
        Welch segments (Hann windows, 50 % overlap), ≥ 2: more average the noise down, fewer
        resolve lower frequencies. The segment length is the largest power of two that gives
        at least this many.
    per_decade : int, optional
        The spectra are averaged in bands of 1/``per_decade`` decade (a band holds at least
        one FFT line), so the fit sees log-spaced points as a swept measurement has.

    Returns
    -------
    FrequencyResponse
        H₁ = S_Tω / S_TT and γ² = |S_Tω|² / (S_TT S_ωω) [1]_ at the bands' mean frequencies,
        from the second FFT line to 0.8 × the Nyquist frequency.

    Raises
    ------
    MeasurementError
        Too short a trace, or a torque without excitation.
    """
    from scipy import signal

    t = np.asarray(t, dtype=float)
    x, y = np.asarray(torque, dtype=float), np.asarray(speed, dtype=float)
    n = len(t)
    if not (x.shape == y.shape == t.shape):
        raise MeasurementError("t, T_M and omega_M must have one length")
    nperseg = 2 ** int(math.floor(math.log2(max(2 * n / (segments + 1), 2))))
    if nperseg < 10 * MIN_POINTS:
        raise MeasurementError(f"{n} samples: a trace needs at least "
                               f"{(segments + 1) * 10 * MIN_POINTS // 2} for {segments} Welch "
                               f"segments of {10 * MIN_POINTS}")
    if not np.std(x) > 0:
        raise MeasurementError("T_M is constant: the trace has no excitation", None, "T_M")
    fs = 1.0 / float(np.median(np.diff(t)))
    kw = dict(fs=fs, nperseg=nperseg, detrend="linear")
    f, Sxx = signal.welch(x, **kw)
    _, Syy = signal.welch(y, **kw)
    _, Sxy = signal.csd(x, y, **kw)              # conj(X) Y: H₁ = S_xy / S_xx
    keep = (f > 0) & (f <= 0.8 * fs / 2) & (np.arange(len(f)) >= 2)
    f, Sxx, Syy, Sxy = f[keep], Sxx[keep], Syy[keep], Sxy[keep]
    band = np.floor(np.log10(f / f[0]) * per_decade).astype(int)
    _, first, counts = np.unique(band, return_index=True, return_counts=True)
    avg = lambda v: np.add.reduceat(v, first) / counts          # noqa: E731
    fb, Pxx, Pyy, Pxy = avg(f), avg(Sxx), avg(Syy), avg(Sxy)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = Pxy / Pxx
        coh = np.clip(np.abs(Pxy) ** 2 / (Pxx * Pyy), 0.0, 1.0)
    ok = np.isfinite(H) & (np.abs(H) > 0) & np.isfinite(coh)
    if ok.sum() < MIN_POINTS:
        raise MeasurementError(f"the trace gives {int(ok.sum())} usable frequencies: a fit "
                               f"needs at least {MIN_POINTS}")
    return FrequencyResponse(2 * math.pi * fb[ok], H[ok], coh[ok], "trace", name)
