"""The time responses a page plots are samples of the full simulation record.

``figures.shown_rows`` keeps, per bucket of samples, the first, the last and each column's
extremes; these helpers check that independently of it: the plotted t are the record's own
sample times (from the first to the last), the values there are the record's, and every
column's largest and smallest value is plotted (no peak or dip is lost).
"""
from __future__ import annotations

import numpy as np

COLUMNS = ("omega_ref", "omega_M", "omega_L", "T_M", "T_s", "d_hat")


def columns_of(sim, names=COLUMNS) -> dict:
    """A SimResult's t and columns as a dict."""
    return {c: np.asarray(getattr(sim, c), dtype=float) for c in ("t",) + tuple(names)}


def plotted_rows(shown: dict, full: dict, rtol: float = 0.0) -> np.ndarray:
    """Indices into ``full`` of the rows in ``shown``; asserts that they are its samples (to
    ``rtol`` of the record's duration: float32 data)."""
    t_full = np.asarray(full["t"], dtype=float)
    t = np.asarray(shown["t"], dtype=float)
    right = np.clip(np.searchsorted(t_full, t), 1, t_full.size - 1)
    idx = np.where(np.abs(t_full[right - 1] - t) <= np.abs(t_full[right] - t), right - 1, right)
    np.testing.assert_allclose(t_full[idx], t, rtol=0, atol=rtol * t_full[-1],
                               err_msg="plotted t are not sample times")
    assert idx[0] == 0 and idx[-1] == t_full.size - 1, "the plot does not span the record"
    assert np.all(np.diff(idx) > 0)
    return idx


def assert_shown(shown: dict, full: dict, names=COLUMNS, rtol=0.0, atol=0.0) -> np.ndarray:
    """``shown`` (a source's data) plots ``full`` (a record): samples, values, extremes.

    Returns the plotted rows' indices.
    """
    idx = plotted_rows(shown, full, rtol)
    for c in names:
        got, want = np.asarray(shown[c], dtype=float), np.asarray(full[c], dtype=float)
        np.testing.assert_allclose(got, want[idx], rtol=rtol, atol=atol, err_msg=c)
        for f in (np.nanmax, np.nanmin):                   # no peak or dip is lost
            np.testing.assert_allclose(f(got), f(want), rtol=rtol, atol=atol, err_msg=c)
    return idx
