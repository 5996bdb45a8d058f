"""Task solvers: who performs a batch of rollouts (dmpbbo's TaskSolver).

A solver turns commanded joint trajectories q, q̇, q̈ (B, N, n) into a
:class:`Rollout`: the trajectory the robot actually follows and the poses of
the frames a task needs, batched over the B rollouts.

- :class:`KinematicSolver`: the commanded trajectory is the followed one;
  forward kinematics of the frames over all B·N samples in one compiled pass
  (:meth:`app.robots.kinematics.FrameChain.rotations_positions`).
- :class:`SimSolver`: each rollout is tracked by the simulated robot
  (``app.execute.sim.SimRobot(robot, plant=...).track(t, q, qd, qdd)``, MuJoCo)
  and the frames follow the *measured* joint positions.

A rollout whose joint values are not finite (a failed one) keeps NaN frame
poses, so its task cost is NaN and the search never chooses it.

Frame velocities and accelerations (``moving`` frames, e.g. the serve's
holder) come from the joint trajectory's q, q̇, q̈, not from differences of the
frame positions on the grid (which amplify a recording's noise and are
one-sided at the ends): with the path ``q(s) = q + s q̇ + ½ s² q̈``, whose first
and second derivatives at s = 0 are q̇ and q̈, the frame origin p(q(s)) has
``d/ds p = J q̇`` and ``d²/ds² p = J q̈ + J̇ q̇`` at s = 0 — exactly the frame's
velocity and acceleration — and two more forward-kinematics passes at
s = ±h (:data:`MOTION_STEP`) give both by central differences in s, with an
error O(h²) of the smooth kinematics only. The kinematic solver's q̇, q̈ are the
primitive's analytic ones; the simulated robot's measured q is differentiated
by a Savitzky–Golay filter (:func:`smooth_derivatives`: a local cubic over
:data:`SMOOTH_WINDOW_S`), well conditioned where plain differences are not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from app.robots.kinematics import FrameChain, compile_chain
from app.tasks.spec import TaskError

__all__ = ["Rollout", "Solver", "KinematicSolver", "SimSolver", "make_solver", "SOLVERS", "MOTION_STEP",
           "SMOOTH_WINDOW_S", "smooth_derivatives"]

FloatArray = NDArray[np.float64]

#: Names of ``--solver``.
SOLVERS = ("kinematic", "sim")
#: The step h [s] along ``q + s q̇ + ½ s² q̈`` of the frame velocity / acceleration (module docstring).
MOTION_STEP = 1e-4
#: The Savitzky–Golay window [s] of a measured trajectory's q̇, q̈ (a cubic fitted over it).
SMOOTH_WINDOW_S = 0.05


@dataclass
class Rollout:
    """A batch of B rollouts on one time grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Times [s] on the primitive's axis.
    q, qd, qdd : ndarray, shape (B, N, n)
        Followed joint positions [rad], velocities [rad/s], accelerations
        [rad/s²], in the robot's joint order.
    commanded : ndarray, shape (B, N, n)
        The commanded positions (equal to ``q`` for the kinematic solver).
    frames : dict of str to (rot (B, N, 3, 3), pos (B, N, 3))
        World rotations and origins [m] of the frames asked for.
    failed : ndarray of bool, shape (B,)
        Rollouts with non-finite joint values (their poses are NaN).
    motion : dict of str to (vel (B, N, 3), acc (B, N, 3))
        World velocity [m/s] and acceleration [m/s²] of the origins of the
        ``moving`` frames asked for (module docstring).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    commanded: FloatArray
    frames: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    failed: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    motion: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)

    @property
    def batch(self) -> int:
        return int(self.q.shape[0])

    def pos(self, frame: str) -> FloatArray:
        return self.frames[frame][1]

    def rot(self, frame: str) -> FloatArray:
        return self.frames[frame][0]


class Solver(Protocol):
    name: str

    def run(self, t: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray,
            frames: tuple[str, ...], coarse: tuple[str, ...] = (), stride: int = 1,
            moving: tuple[str, ...] = ()) -> Rollout: ...


class _FrameKinematics:
    """Forward kinematics of named frames of one robot over (B, N, n) joint arrays."""

    def __init__(self, robot: Any) -> None:
        self.robot = robot
        self._chains: dict[str, FrameChain] = {}
        urdf = robot.urdf
        names = list(urdf.actuated_joint_names)
        dof = [int(i[0]) for i in urdf.actuated_dof_indices]
        index = {nm: dof[i] for i, nm in enumerate(names)}
        self._columns = np.array([index[nm] for nm in robot.urdf_joint_names], dtype=np.intp)
        self._base = robot.urdf_cfg(np.asarray(robot.home, float))  # unused actuated joints: as the viewer

    def check_frame(self, frame: str) -> str:
        """The link of ``frame``; TaskError naming the robot's frames when it has none such."""
        link = self.robot.resolve_frame(frame)
        links = {lk.name for lk in self.robot.urdf.robot.links}
        if link not in links:
            named = ", ".join(sorted(self.robot.frames)) or "none"
            raise TaskError(f"robot {self.robot.name!r} has no frame {frame!r} (named frames: {named}; "
                            f"or any of its {len(links)} links)")
        return link

    def chain(self, frame: str) -> FrameChain:
        link = self.check_frame(frame)
        ch = self._chains.get(link)
        if ch is None:
            ch = compile_chain(self.robot.urdf, link)
            self._chains[link] = ch
        return ch

    def poses(self, q: FloatArray, frames: tuple[str, ...], coarse: tuple[str, ...] = (),
              stride: int = 1) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Poses of ``frames`` at every sample and of ``coarse`` frames at every ``stride``-th one."""
        cfg = np.broadcast_to(self._base, q.shape[:-1] + self._base.shape).copy()
        cfg[..., self._columns] = q
        out = {f: self.chain(f).rotations_positions(cfg) for f in dict.fromkeys(frames)}
        rest = [f for f in dict.fromkeys(coarse) if f not in out]
        if rest:
            sub = np.ascontiguousarray(cfg[..., ::stride, :]) if cfg.ndim == 3 else cfg
            out.update({f: self.chain(f).rotations_positions(sub) for f in rest})
        return out

    def motion(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, frames: tuple[str, ...],
               h: float = MOTION_STEP, here: dict[str, tuple[FloatArray, FloatArray]] | None = None,
               ) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Velocity [m/s] and acceleration [m/s²] (…, 3) of the frames' origins along q, q̇, q̈ (…, n).

        Central differences in s of p(q + s q̇ + ½ s² q̈) at s = ±h (module docstring); ``here``:
        the frames' poses at q when already known.
        """
        if not frames:
            return {}
        bend = 0.5 * h * h * qdd
        plus = self.poses(q + h * qd + bend, frames)
        minus = self.poses(q - h * qd + bend, frames)
        if here is None or any(f not in here for f in frames):
            here = self.poses(q, frames)
        return {f: ((plus[f][1] - minus[f][1]) / (2 * h), (plus[f][1] - 2 * here[f][1] + minus[f][1]) / (h * h))
                for f in frames}


def smooth_derivatives(t: FloatArray, q: FloatArray, window_s: float = SMOOTH_WINDOW_S,
                       ) -> tuple[FloatArray, FloatArray]:
    """q̇, q̈ of a measured trajectory q (…, N, n) on a uniform grid t (N,) [s], Savitzky–Golay smoothed.

    A cubic fitted over ``window_s`` seconds around each sample (at least 5
    samples, at most N; the ends by a fit over the first / last window), so
    a recording's sample noise is not amplified by 1/Δt² as plain
    differences amplify it.
    """
    from scipy.signal import savgol_filter

    n = t.size
    dt = float(t[1] - t[0])
    w = int(round(window_s / dt)) | 1
    w = max(5, min(w, n if n % 2 else n - 1))
    if n < 5:
        qd = np.gradient(q, dt, axis=-2)
        return qd, np.gradient(qd, dt, axis=-2)
    return (savgol_filter(q, w, 3, deriv=1, delta=dt, axis=-2, mode="interp"),
            savgol_filter(q, w, 3, deriv=2, delta=dt, axis=-2, mode="interp"))


def _finite_rows(q: FloatArray) -> NDArray[np.bool_]:
    return ~np.all(np.isfinite(q.reshape(q.shape[0], -1)), axis=1)


class KinematicSolver:
    """The commanded trajectory and forward kinematics, batched (module docstring)."""

    name = "kinematic"

    def __init__(self, robot: Any) -> None:
        self.kin = _FrameKinematics(robot)

    def run(self, t: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray,
            frames: tuple[str, ...], coarse: tuple[str, ...] = (), stride: int = 1,
            moving: tuple[str, ...] = ()) -> Rollout:
        """Rollouts of commanded (B, N, n) trajectories; see :class:`Rollout`.

        ``coarse`` frames (the clearance checks') are posed at every
        ``stride``-th sample only; ``moving`` frames also get their velocity
        and acceleration from the commanded q, q̇, q̈.
        """
        failed = _finite_rows(q) | _finite_rows(qd) | _finite_rows(qdd)
        poses = self.kin.poses(q, frames, coarse, stride)
        return Rollout(t=t, q=q, qd=qd, qdd=qdd, commanded=q, frames=poses, failed=failed,
                       motion=self.kin.motion(q, qd, qdd, moving, here=poses))


class SimSolver:
    """Each rollout tracked by the simulated robot; frames from the measured positions.

    Parameters
    ----------
    robot : Robot
    plant : {"pd", "ideal"} or None
        Passed to ``SimRobot(robot, plant=plant)`` (MuJoCo rigid-body
        dynamics under PD + feed-forward, or the command itself); None for
        the simulator's default ("pd").
    """

    name = "sim"

    def __init__(self, robot: Any, plant: Any = None) -> None:
        try:
            from app.execute.sim import SimRobot  # the execution engineer's simulated WAM
        except ImportError as exc:
            raise TaskError(f"--solver sim needs the simulated robot (app.execute.sim), which this "
                            f"installation lacks ({exc}); use --solver kinematic") from None
        try:
            self.sim = SimRobot(robot, **({} if plant is None else {"plant": plant}))
        except ValueError as exc:
            raise TaskError(f"--solver sim: cannot simulate robot {robot.name!r}: {exc}") from None
        self.kin = _FrameKinematics(robot)

    def run(self, t: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray,
            frames: tuple[str, ...], coarse: tuple[str, ...] = (), stride: int = 1,
            moving: tuple[str, ...] = ()) -> Rollout:
        failed = _finite_rows(q) | _finite_rows(qd) | _finite_rows(qdd)
        measured = np.full_like(q, np.nan)
        for b in np.flatnonzero(~failed):
            try:
                out = self.sim.track(t, q[b], qd[b], qdd[b])
            except (ValueError, RuntimeError, FloatingPointError):
                failed[b] = True
                continue
            qm = np.asarray(out["q"] if isinstance(out, dict) else out.q, dtype=float)
            tm = np.asarray(out["t"] if isinstance(out, dict) else getattr(out, "t", t), dtype=float)
            if qm.shape[0] != t.size or not np.allclose(tm, t):
                # the simulator runs on its own ticks: back onto the rollout grid
                qm = np.stack([np.interp(t, tm, qm[:, j]) for j in range(qm.shape[1])], axis=1)
            if qm.shape != q[b].shape or not np.all(np.isfinite(qm)):
                failed[b] = True
                continue
            measured[b] = qm
        qm = np.nan_to_num(measured)
        qdm, qddm = smooth_derivatives(t, qm)
        poses = self.kin.poses(qm, frames, coarse, stride)
        return Rollout(t=t, q=measured, qd=qdm, qdd=qddm, commanded=q, frames=poses, failed=failed,
                       motion=self.kin.motion(qm, qdm, qddm, moving, here=poses))


def make_solver(name: str, robot: Any, plant: Any = None) -> KinematicSolver | SimSolver:
    """The solver ``name`` (:data:`SOLVERS`) for ``robot``."""
    if name == "kinematic":
        return KinematicSolver(robot)
    if name == "sim":
        return SimSolver(robot, plant=plant)
    raise TaskError(f"solver: expected one of {', '.join(SOLVERS)}, got {name!r}")
