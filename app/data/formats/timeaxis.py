"""The time axis of a recording: monotonic checks, degenerate SL stamps, uniform grids, resampling."""

from __future__ import annotations

import math

import numpy as np

from app.data.formats.common import _DEGENERATE_SHARE, _UNIFORM_TOL, DEFAULT_RATE, FloatArray, RecordingError


def _check_increasing(label: str, t: FloatArray, fmt: str, lines: list[int] | None) -> None:
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if not bad.size:
        return
    k = int(bad[0]) + 1
    where = f"line {lines[k]}" if lines is not None else f"array 't', row {k}"
    prev = f"line {lines[k - 1]}" if lines is not None else f"row {k - 1}"
    if dt[k - 1] == 0:
        raise RecordingError(f"{label}, {where}: repeated time stamp {t[k]:.9g} s (same as {prev}); "
                             "expected strictly increasing time stamps")
    raise RecordingError(f"{label}, {where}: time goes backwards ({t[k]:.9g} s after {t[k - 1]:.9g} s); "
                         "expected strictly increasing time stamps")


def _sl_time(label: str, t: FloatArray, lines: list[int], rate: float | None) -> tuple[FloatArray, list[str]]:
    """Decide whether an SL time column is usable; return the time axis and notes."""
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if back.size:
        k = int(back[0]) + 1
        raise RecordingError(f"{label}, line {lines[k]}, column 1 (time): time goes backwards "
                             f"({t[k]:.9g} after {t[k - 1]:.9g}); expected non-decreasing time stamps")
    same = dt == 0
    n_repeats = int(np.count_nonzero(same))  # a count, not an index array of (nearly) every row
    if n_repeats == 0:
        return t, []
    if n_repeats >= _DEGENERATE_SHARE * dt.size:
        r = DEFAULT_RATE if rate is None else rate
        how = "from --rate/rate" if rate is not None else "the default"
        # a row repeats when its stamp equals the previous row's: rows 2..N can, so count of N rows
        why = "constant" if t[0] == t[-1] else f"repeated on {n_repeats} of {t.size} rows"
        note = (f"assumed a sample rate of {r:g} Hz ({how}): the time column is {why} "
                f"(printed with too few digits) and cannot be used as a time axis")
        return np.arange(t.size, dtype=float) / r, [note]  # exactly uniform: _uniform keeps it
    k = int(np.argmax(same)) + 1
    raise RecordingError(f"{label}, line {lines[k]}, column 1 (time): repeated time stamp {t[k]:.9g} "
                         f"(same as line {lines[k - 1]}); expected strictly increasing time stamps")


def _uniform(
    label: str, t: FloatArray, q: FloatArray, rate: float | None
) -> tuple[FloatArray, FloatArray, list[str], float]:
    """Put (t, q) on a uniform grid; returns (t, q, notes, rate [Hz]).

    Steps within 0.1 % of the median are print rounding: the grid is rebuilt
    exactly, without interpolation. Anything else is resampled (noted).
    """
    dt = np.diff(t)
    med = float(np.median(dt))
    dev = float(np.max(np.abs(dt - med)))
    file_rate = _nice_rate(1.0 / med)
    uniform = dev <= _UNIFORM_TOL * med
    if uniform and (rate is None or abs(file_rate - rate) <= _UNIFORM_TOL * rate):
        r = file_rate if rate is None else rate
        return t[0] + np.arange(t.size) / r, q, [], r
    r = rate if rate is not None else file_rate
    n = int(math.floor((t[-1] - t[0]) * r * (1 + 1e-12))) + 1
    if n < 2:
        raise RecordingError(f"{label}: only {n} sample at {r:g} Hz over {t[-1] - t[0]:g} s; need at least 2")
    grid = t[0] + np.arange(n) / r
    qn = _interp_columns(grid, t, q)
    if not uniform:
        note = (f"resampled irregular time stamps (steps {dt.min():.6g}-{dt.max():.6g} s) by linear "
                f"interpolation onto a uniform {r:g} Hz grid ({t.size} -> {n} samples)")
    else:
        note = f"resampled from {file_rate:g} Hz to {r:g} Hz by linear interpolation ({t.size} -> {n} samples)"
    return grid, qn, [note], r


def _nice_rate(r: float) -> float:
    """``r`` rounded to 6 significant digits when that is within float noise (1e-6)."""
    nice = float(f"{r:.6g}")
    return nice if abs(nice - r) <= 1e-6 * r else r


def _interp_columns(x: FloatArray, xp: FloatArray, fp: FloatArray) -> FloatArray:
    """Linear interpolation of every column of ``fp`` (M, n) at ``x`` (K,); vectorised."""
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    w = ((x - xp[i]) / (xp[i + 1] - xp[i]))[:, None]
    return fp[i] * (1.0 - w) + fp[i + 1] * w
