"""Plain data the dashboard plays: a :class:`Clip` is what the scene and the
plots show for the current selection.

The store is the truth; a clip is a read-only snapshot built from it when the
selection changes (or a primitive is shown) and swapped in atomically, so the
player thread never sees a half-built one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Clip:
    """One playable selection: a demonstration (or a whole recording) and,
    when one exists, the learned primitive evaluated on the same times.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Playback times in seconds, starting at 0, increasing.
    q : ndarray, shape (M, n)
        Joint angles of the demonstration in radians (recording column order).
    q_ghost : ndarray, shape (M, n) or None
        The primitive's joint angles at ``t`` (None: no primitive).
    path : ndarray, shape (M, 3) or None
        Racket-centre path of the demonstration in metres (world frame).
    ghost_path : ndarray, shape (M, 3) or None
        Racket-centre path of the primitive.
    balls : ndarray, shape (K, 4) or None
        Ball observations ``(t [s] on the clip's clock, x, y, z [m])``.
    label : str
        What is playing, for the status line.
    recording_id, demo_id : int or None
        Store ids of the selection (demo_id None: the whole recording).
    """

    t: FloatArray
    q: FloatArray
    q_ghost: FloatArray | None = None
    path: FloatArray | None = None
    ghost_path: FloatArray | None = None
    balls: FloatArray | None = None
    label: str = ""
    recording_id: int | None = None
    demo_id: int | None = None
    extras: dict[str, object] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        """Length of the clip in seconds (0 for a single sample)."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def index_at(self, time: float) -> int:
        """Index of the last sample at or before ``time`` seconds (clamped)."""
        i = int(np.searchsorted(self.t, time, side="right")) - 1
        return min(max(i, 0), self.t.size - 1)

    def ball_at(self, time: float, window: float = 0.05) -> FloatArray | None:
        """Ball position (3,) observed closest to ``time`` within ``window`` s."""
        if self.balls is None or self.balls.shape[0] == 0:
            return None
        j = int(np.argmin(np.abs(self.balls[:, 0] - time)))
        if abs(self.balls[j, 0] - time) > window:
            return None
        return self.balls[j, 1:4]


def empty_clip(n_joints: int, home: FloatArray | None = None) -> Clip:
    """A one-sample clip holding the robot at ``home`` (or zeros)."""
    q = np.zeros((1, n_joints)) if home is None else np.asarray(home, float)[None, :]
    return Clip(t=np.zeros(1), q=q, label="nothing selected")
