"""The via-point task: a robot frame passes a point at a time (or within a window).

Cost of a rollout (each term named in :class:`~app.tasks.terms.Costs`):

    distance + normal_weight · normal_error + shared terms (:mod:`app.tasks.terms`)

``distance`` [m] is |p(T) − point| with p(T) linearly interpolated between
the two grid samples around T (exact to O(Δt²·|p̈|), well under a millimetre
at 500 Hz), or the smallest |p(t) − point| over the window's samples;
``normal_error`` [rad] is the angle between the frame's z axis there and the
wanted normal. ``reached`` (info) is ``distance <= tolerance``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from app.tasks.solver import Rollout, _FrameKinematics
from app.tasks.spec import TaskError, ViaPointSpec
from app.tasks.terms import Costs, Scene, common_terms

__all__ = ["ViaPointTask", "closest_reachable"]

FloatArray = NDArray[np.float64]


class ViaPointTask:
    """A :class:`~app.tasks.spec.ViaPointSpec` bound to a time grid and a scene."""

    def __init__(self, spec: ViaPointSpec, t: FloatArray, scene: Scene) -> None:
        self.spec, self.t, self.scene = spec, t, scene
        t0, t1 = float(t[0]), float(t[-1])
        if spec.time is not None:
            if not t0 <= spec.time <= t1:
                raise TaskError(f"task: field 'time' {spec.time:g} s is outside the primitive's domain "
                                f"[{t0:g}, {t1:g}] s")
            i = int(np.clip(np.searchsorted(t, spec.time) - 1, 0, t.size - 2))
            self._i, self._w = i, (spec.time - t[i]) / (t[i + 1] - t[i])
            self._mask = None
        else:
            lo, hi = spec.window  # type: ignore[misc]
            if hi < t0 or lo > t1:
                raise TaskError(f"task: field 'window' [{lo:g}, {hi:g}] s does not overlap the primitive's "
                                f"domain [{t0:g}, {t1:g}] s")
            mask = (t >= lo) & (t <= hi)
            if not mask.any():
                mask[int(np.argmin(np.abs(t - 0.5 * (lo + hi))))] = True
            self._mask = mask
        self.frames = (spec.frame,)

    @property
    def kind(self) -> str:
        return "viapoint"

    def frame_at(self, r: Rollout) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position (B, 3), z axis (B, 3), time (B,)) of the frame where the task measures it."""
        pos, rot = r.pos(self.spec.frame), r.rot(self.spec.frame)
        point = np.asarray(self.spec.point)
        if self._mask is None:
            i, w = self._i, self._w
            p = (1 - w) * pos[:, i] + w * pos[:, i + 1]
            z = (1 - w) * rot[:, i, :, 2] + w * rot[:, i + 1, :, 2]
            return p, z, np.full(r.batch, self.spec.time)
        idx = np.flatnonzero(self._mask)
        d = np.linalg.norm(pos[:, idx] - point, axis=2)
        j = idx[np.argmin(np.where(np.isfinite(d), d, np.inf), axis=1)]
        b = np.arange(r.batch)
        return pos[b, j], rot[b, j, :, 2], self.t[j]

    def evaluate(self, r: Rollout) -> Costs:
        """Costs of a batch of rollouts (module docstring)."""
        p, z, when = self.frame_at(r)
        dist = np.linalg.norm(p - np.asarray(self.spec.point), axis=1)
        total, terms = common_terms(r, self.scene, self.spec.common)
        terms = {"distance": dist, **terms}
        total = total + dist
        if self.spec.normal is not None:
            zn = z / np.linalg.norm(z, axis=1, keepdims=True)
            err = np.arccos(np.clip(zn @ np.asarray(self.spec.normal), -1.0, 1.0))
            terms["normal_error"] = err
            total = total + self.spec.normal_weight * err
        total = np.where(r.failed | ~np.isfinite(total), np.nan, total)
        info = {"reached": dist <= self.spec.tolerance, "at_time": when, "frame_position": p}
        return Costs(total=total, terms=terms, info=info)

    def goal_tolerance(self) -> float:
        return self.spec.tolerance

    def solved(self, costs: Costs) -> NDArray[np.bool_]:
        """Rollouts that reach the point within the tolerance."""
        return np.asarray(costs.info["reached"], bool)


def closest_reachable(kin: _FrameKinematics, frame: str, point: Any, starts: FloatArray,
                      lower: FloatArray, upper: FloatArray) -> tuple[FloatArray, float, FloatArray]:
    """The reachable position of ``frame`` nearest ``point`` within the joint limits.

    Parameters
    ----------
    kin : _FrameKinematics
    frame : str
    point : array_like (3,)
        World position [m].
    starts : ndarray (S, n)
        Starting configurations [rad] (e.g. the primitive's posture at the
        via-point time, the home posture, random in-limit ones).
    lower, upper : ndarray (n,)
        Limits [rad] (infinite ones are clipped to ±2π).

    Returns
    -------
    (position (3,), distance [m], configuration (n,))
    """
    target = np.asarray(point, float)
    lo = np.where(np.isfinite(lower), lower, -2 * np.pi)
    hi = np.where(np.isfinite(upper), upper, 2 * np.pi)
    best: tuple[float, FloatArray, FloatArray] | None = None

    def res(q: FloatArray) -> FloatArray:
        return kin.poses(q[None], (frame,))[frame][1][0] - target

    for q0 in starts:
        q0 = np.clip(q0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(res, q0, bounds=(lo, hi), xtol=1e-10, ftol=1e-12, max_nfev=200)
        d = float(np.linalg.norm(sol.fun))
        if best is None or d < best[0]:
            best = (d, sol.fun + target, sol.x)
        if d < 1e-6:
            break
    assert best is not None
    return best[1], best[0], best[2]
