"""The two data types that flow from the robot into training.

A :class:`Recording` is a raw joint-space stream as it came from a file or the
robot; a :class:`Demonstration` is a window of one recording that is used for
training. Both are plain, immutable containers; readers live in
:mod:`app.data.formats`, windowing in :mod:`app.data.segment`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Recording", "Demonstration"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Recording:
    """A joint-space stream on a uniform time grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times in seconds, strictly increasing and uniform.
    q : ndarray, shape (N, n)
        Joint angles in radians, one column per joint.
    joint_names : tuple of str, length n
        Names of the joints, in column order.
    sample_rate : float
        Samples per second (Hz); ``1 / (t[1] - t[0])``.
    source : str
        Where the data came from (a file path, ``"synthetic"``, ...).
    name : str
        A short human-readable label (defaults to the file stem).
    notes : tuple of str
        Warnings raised while reading (resampling, assumed rate, ...).
    balls : ndarray, shape (M, 4), optional
        Ball observations (t [s], x, y, z [m]) when the recording has them.
    time_origin_ns : int, optional
        Absolute time of ``t = 0`` in ns since the epoch, when the source
        had absolute stamps (a bag): ``t`` itself stays relative, exact.
    """

    t: FloatArray
    q: FloatArray
    joint_names: tuple[str, ...]
    sample_rate: float
    source: str = ""
    name: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)
    balls: FloatArray | None = None
    time_origin_ns: int | None = None

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.q.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    @property
    def duration(self) -> float:
        """Duration ``t[-1] - t[0]`` in seconds."""
        return float(self.t[-1] - self.t[0])


@dataclass(frozen=True, eq=False)
class Demonstration:
    """A window ``[start, stop)`` (sample indices) of a recording.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Times in seconds, shifted so that ``t[0] == 0``.
    q : ndarray, shape (M, n)
        Joint angles in radians.
    joint_names : tuple of str
        Joint names, in column order.
    start, stop : int
        Sample indices of the window in the recording (``stop`` exclusive).
    recording_id : int or None
        Store id of the recording, once stored.
    source : str
        The recording's source, for provenance in the model file.
    """

    t: FloatArray
    q: FloatArray
    joint_names: tuple[str, ...]
    start: int
    stop: int
    recording_id: int | None = None
    source: str = ""

    @property
    def n_samples(self) -> int:
        """Number of samples M."""
        return int(self.q.shape[0])
