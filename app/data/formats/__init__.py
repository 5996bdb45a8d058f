"""Readers and writers for joint-space recordings.

Three input formats are understood, chosen by file extension or, failing
that, by content:

**SL text dumps** (``.txt``, ``.dat``, ``.log`` or any whitespace-separated
numeric text)
    One sample a row: a time column, then one column per joint (radians).
    The lab's dumps print the time with five significant digits
    (``1.5351e+09``), so it is constant or repeats for several rows and cannot
    serve as a time axis. Such *degenerate* time stamps (the column never
    decreases but repeats on at least half of the rows) are replaced by
    ``t = k / rate`` with ``rate`` from the caller (default
    :data:`DEFAULT_RATE` = 500 Hz); the recording's ``notes`` say so and a
    :class:`RecordingWarning` is emitted (and logged).
**CSV with a header** (``.csv``)
    A header row naming the columns; a time column called ``t`` or ``time``
    (seconds, case-insensitive) and one column per joint, by name. Lines
    starting with ``#`` are comments.
**NumPy archives** (``.npz``)
    Arrays ``t`` (N,) in seconds and ``q`` (N, n) in radians, optionally
    ``joint_names`` (n,) of str and ``balls`` (M, 4): ball observations
    (t [s] on the clock of ``t``, x, y, z [m]) that go into
    ``Recording.balls``. Files written by ``lsdp segment`` also carry
    ``start``/``stop``; they are ignored here.

Time stamps that are strictly increasing but not uniform (more than 0.1 % of
the median step apart) are resampled by linear interpolation onto a uniform
grid, at ``rate`` if given, else at the median rate; the notes say so.

Every problem with a file raises :class:`RecordingError` (a
:class:`ValueError`) naming the file, the line (1-based, as an editor shows
it) or column, and what was expected.

Ball observations (``ball_*.txt``: time, x, y, z) are read by
:func:`read_balls` (a file) and :func:`read_balls_bytes` (an upload); they are
irregular by nature and are not resampled.

One module per format ({sl, csv, npz, balls}.py) plus the shared text parser
(``text.py``), time-axis rules (``timeaxis.py``) and the dispatch (``reader.py``);
this package re-exports the public API.
"""

from __future__ import annotations

from app.data.formats.balls import read_balls, read_balls_bytes
from app.data.formats.common import DEFAULT_RATE, WAM_JOINT_NAMES, RecordingError, RecordingWarning
from app.data.formats.csv import write_csv
from app.data.formats.npz import write_npz
from app.data.formats.reader import read_bytes, read_recording, write_recording
from app.data.formats.sl import write_sl

__all__ = [
    "DEFAULT_RATE",
    "WAM_JOINT_NAMES",
    "RecordingError",
    "RecordingWarning",
    "read_recording",
    "read_bytes",
    "read_balls",
    "read_balls_bytes",
    "write_npz",
    "write_csv",
    "write_sl",
    "write_recording",
]
