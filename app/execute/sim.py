"""The simulated robot: joint-space PD with inverse-dynamics feed-forward on a MuJoCo model.

Offline (no sockets, no clock)::

    sim = SimRobot(get_robot("wam7"))
    tr = sim.track(t, q, qd, qdd)        # what the arm did with these setpoints
    tr.q - tr.q_cmd                      # tracking error, rad

Online (one control tick at a time, what ``lsdp sim-robot`` runs)::

    sim.reset()                          # at home, at rest
    q, qd, effort = sim.step(q_cmd, qd_cmd, qdd_cmd)

Each tick the command (q_ref, q̇_ref, q̈_ref) becomes the torque

    τ = ID(q_ref, q̇_ref, q̈_ref) + kp (q_ref − q) + kd (q̇_ref − q̇),  |τ| ≤ effort limit,

ID being MuJoCo's inverse dynamics (``mj_inverse``: inertia, Coriolis,
gravity), held for one period 1 / rate_hz while MuJoCo integrates. The
feed-forward and the PD target depend on the command only, so an offline
track computes all controls first and lets ``mujoco.rollout`` integrate the
whole movement in C. ``plant="ideal"`` tracks perfectly (q = q_ref) and
reports the torque the movement asks for (not clipped: it shows what the
limits would cut).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import mujoco
import numpy as np
from mujoco import rollout
from numpy.typing import ArrayLike, NDArray

from app.execute.plant import Plant, build_plant, effort_limits_of

if TYPE_CHECKING:
    from app.robots import Robot

__all__ = ["SimRobot", "Tracking", "resample_command"]

FloatArray = NDArray[np.float64]
PlantKind = Literal["pd", "ideal"]


@dataclass(frozen=True)
class Tracking:
    """What the simulated robot did with a commanded movement, one row per control tick.

    Attributes
    ----------
    t : ndarray, shape (N,)
        The command's times, s (the plant's ticks t0 + k / rate_hz when
        the command came on them).
    q_cmd, qd_cmd : ndarray, shape (N, n)
        Commanded position (rad) and velocity (rad/s) at each tick.
    q, qd : ndarray, shape (N, n)
        Measured position (rad, with sensor noise if any) and velocity (rad/s)
        at each tick's time (the PD plant: the state reached under the
        earlier commands; the ideal plant: the command acting at that tick).
    effort : ndarray, shape (N, n)
        Joint torque applied during the tick, N·m (clipped to the limits for
        the PD plant; the demanded torque for the ideal one).
    effort_limits : ndarray, shape (n,)
        |τ| bounds, N·m (inf when unknown).
    joint_names : tuple of str
    """

    t: FloatArray
    q_cmd: FloatArray
    qd_cmd: FloatArray
    q: FloatArray
    qd: FloatArray
    effort: FloatArray
    effort_limits: FloatArray
    joint_names: tuple[str, ...]

    @property
    def error(self) -> FloatArray:
        """Tracking error q − q_cmd, rad, shape (N, n)."""
        return self.q - self.q_cmd


def _interp_rows(src: FloatArray, dst: FloatArray, *arrays: FloatArray) -> list[FloatArray]:
    """Each (K, n) array sampled at ``src`` interpolated linearly onto ``dst`` (clamped at the ends)."""
    idx = np.clip(np.searchsorted(src, dst, side="right") - 1, 0, src.size - 2)
    w = np.clip((dst - src[idx]) / (src[idx + 1] - src[idx]), 0.0, 1.0)[:, None]
    return [a[idx] * (1.0 - w) + a[idx + 1] * w for a in arrays]


def resample_command(t: ArrayLike, q: ArrayLike, qd: ArrayLike | None, qdd: ArrayLike | None,
                     rate_hz: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A command sampled on the control ticks t0 + k / rate_hz (linear interpolation).

    Parameters
    ----------
    t : array (N,)
        Strictly increasing times, s, N ≥ 2.
    q : array (N, n)
        Positions, rad.
    qd, qdd : array (N, n), optional
        Velocities (rad/s) and accelerations (rad/s²); finite differences of
        ``q`` when not given.
    rate_hz : float

    Returns
    -------
    ticks : (K,), q, qd, qdd : (K, n)
        K = ceil((t_end − t0) · rate_hz) + 1 (the last tick at or just past
        t_end; the command held at its last value there); exactly the input
        when ``t`` is already the tick grid.

    Raises
    ------
    ValueError
        For wrong shapes, non-finite values or times not increasing.
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if t.ndim != 1 or t.size < 2 or q.ndim != 2 or q.shape[0] != t.size:
        raise ValueError(f"expected t (N,) with N >= 2 and q (N, n); got t {t.shape}, q {q.shape}")
    if not (np.diff(t) > 0).all():
        raise ValueError("t must be strictly increasing (s)")
    qd = np.gradient(q, t, axis=0) if qd is None else np.asarray(qd, dtype=np.float64)
    qdd = np.gradient(qd, t, axis=0) if qdd is None else np.asarray(qdd, dtype=np.float64)
    for name, arr in (("qd", qd), ("qdd", qdd)):
        if arr.shape != q.shape:
            raise ValueError(f"{name} has shape {arr.shape}; expected {q.shape} like q")
    if not all(np.isfinite(a).all() for a in (t, q, qd, qdd)):
        raise ValueError("NaN or inf in the command; expected finite t, q, qd, qdd")
    dt = 1.0 / rate_hz
    k = int(np.ceil((t[-1] - t[0]) / dt - 1e-6)) + 1
    ticks = t[0] + dt * np.arange(k)
    if k == t.size and np.allclose(ticks, t, rtol=0, atol=1e-9):
        return t.copy(), q.copy(), qd.copy(), qdd.copy()
    qi, qdi, qddi = _interp_rows(t, ticks, q, qd, qdd)
    return ticks, qi, qdi, qddi


class SimRobot:
    """A simulated robot arm tracking joint setpoints at ``rate_hz``.

    Parameters
    ----------
    robot : Robot
        The arm (its URDF must carry inertial data for ``plant="pd"``).
    plant : {"pd", "ideal"} or None
        "pd" (also None): MuJoCo rigid-body dynamics under PD + feed-forward within the
        effort limits; "ideal": the measured state is the command.
    noise_std : float
        Standard deviation of the Gaussian noise on measured positions, rad.
    latency_s : float
        Delay between a command's arrival and its effect, s (whole ticks).
    rate_hz : float
        Control rate, Hz.
    home : array (n,), optional
        Start posture of :meth:`reset`, rad; robot.home when None.
    seed : int, optional
        Seed of the noise generator.
    kp, kd : array (n,), optional
        PD gains overriding the robot's (``pd_gains`` of robot.json, else derived).
    """

    def __init__(self, robot: Robot, *, plant: PlantKind | None = "pd", noise_std: float = 0.0,
                 latency_s: float = 0.0, rate_hz: float = 500.0, home: ArrayLike | None = None,
                 seed: int | None = None, kp: ArrayLike | None = None, kd: ArrayLike | None = None) -> None:
        plant = "pd" if plant is None else plant
        if plant not in ("pd", "ideal"):
            raise ValueError(f"plant is {plant!r}; expected 'pd' or 'ideal'")
        if not np.isfinite(noise_std) or noise_std < 0:
            raise ValueError(f"noise_std is {noise_std}; expected >= 0 rad")
        if not np.isfinite(latency_s) or latency_s < 0:
            raise ValueError(f"latency_s is {latency_s}; expected >= 0 s")
        self.robot = robot
        self.plant_kind: PlantKind = plant
        self.noise_std = float(noise_std)
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.latency_ticks = int(round(latency_s * self.rate_hz))
        self.joint_names = tuple(robot.joint_names)
        n = robot.n_joints
        self.home = np.asarray(robot.home if home is None else home, dtype=np.float64)
        if self.home.shape != (n,) or not np.isfinite(self.home).all():
            raise ValueError(f"home has shape {self.home.shape}; expected {n} finite joint angles (rad)")
        self._rng = np.random.default_rng(seed)
        self.plant: Plant | None
        try:
            self.plant = build_plant(robot, rate_hz=self.rate_hz,
                                     kp=None if kp is None else np.asarray(kp, dtype=np.float64),
                                     kd=None if kd is None else np.asarray(kd, dtype=np.float64))
        except ValueError:
            if plant == "pd":
                raise
            self.plant = None  # ideal without masses: no torques to report
        self.effort_limits = self.plant.effort_limits if self.plant is not None else effort_limits_of(robot)
        if self.plant is not None:
            self._data = mujoco.MjData(self.plant.model)
            self._inv = mujoco.MjData(self.plant.model)
        self.reset()

    # ---------------------------------------------------------------- online
    def reset(self, q: ArrayLike | None = None, qd: ArrayLike | None = None) -> None:
        """Put the robot at ``q`` (home when None) with velocity ``qd`` (rest when None)."""
        n = len(self.joint_names)
        self.q = np.array(self.home if q is None else q, dtype=np.float64).reshape(n)
        self.qd = np.zeros(n) if qd is None else np.array(qd, dtype=np.float64).reshape(n)
        self.effort = np.zeros(n)
        self.time = 0.0
        self._queue: deque[tuple[FloatArray, FloatArray, FloatArray]] = deque()
        if self.plant is not None:
            mujoco.mj_resetData(self.plant.model, self._data)
            self._set_state(self._data, self.q, self.qd)
            mujoco.mj_forward(self.plant.model, self._data)

    def measured(self) -> FloatArray:
        """The measured position now, rad (n,): the state plus sensor noise."""
        if self.noise_std > 0:
            return self.q + self._rng.normal(0.0, self.noise_std, self.q.shape)
        return self.q.copy()

    def step(self, q_cmd: ArrayLike, qd_cmd: ArrayLike | None = None,
             qdd_cmd: ArrayLike | None = None) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Advance one tick under a command.

        Parameters
        ----------
        q_cmd : array (n,)
            Setpoint, rad.
        qd_cmd, qdd_cmd : array (n,), optional
            Feed-forward velocity (rad/s) and acceleration (rad/s²); 0 when None.

        Returns
        -------
        q, qd, effort : ndarray (n,)
            Measured position (rad, with noise), velocity (rad/s) after the
            tick, torque applied during it (N·m).
        """
        n = len(self.joint_names)
        cmd = (np.asarray(q_cmd, dtype=np.float64).reshape(n),
               np.zeros(n) if qd_cmd is None else np.asarray(qd_cmd, dtype=np.float64).reshape(n),
               np.zeros(n) if qdd_cmd is None else np.asarray(qdd_cmd, dtype=np.float64).reshape(n))
        self._queue.append(cmd)
        if len(self._queue) <= self.latency_ticks:  # nothing has arrived yet: hold where it is
            q_ref, qd_ref, qdd_ref = self.q.copy(), np.zeros(n), np.zeros(n)
        else:
            q_ref, qd_ref, qdd_ref = self._queue.popleft()
        if self.plant is None or self.plant_kind == "ideal":
            self.effort = self._inverse(q_ref[None], qd_ref[None], qdd_ref[None])[0]
            self.q, self.qd = q_ref.copy(), qd_ref.copy()
        else:
            p = self.plant
            ff = self._inverse(q_ref[None], qd_ref[None], qdd_ref[None])[0]
            self._data.ctrl[: p.n] = q_ref + (p.kd * qd_ref + ff) / p.kp
            self._data.ctrl[p.n:] = p.hold
            mujoco.mj_step(p.model, self._data)
            self.effort = self._data.actuator_force[: p.n].copy()
            self.q = self._data.qpos[p.qpos_index].copy()
            self.qd = self._data.qvel[p.dof_index].copy()
        self.time += self.dt
        return self.measured(), self.qd.copy(), self.effort.copy()

    # --------------------------------------------------------------- offline
    def track(self, t: ArrayLike, q: ArrayLike, qd: ArrayLike | None = None, qdd: ArrayLike | None = None,
              *, start: ArrayLike | None = None, start_velocity: ArrayLike | None = None) -> Tracking:
        """Execute a commanded movement offline and return what the robot did.

        Parameters
        ----------
        t : array (N,)
            Command times, s, strictly increasing (resampled onto the ticks
            t0 + k / rate_hz when not already on them).
        q : array (N, n)
            Commanded positions, rad.
        qd, qdd : array (N, n), optional
            Commanded velocities (rad/s) and accelerations (rad/s²), the
            feed-forward; finite differences of ``q`` when not given.
        start, start_velocity : array (n,), optional
            The robot's state at t0; the command's first sample (at that
            velocity) when None.

        Returns
        -------
        Tracking
            On the given times ``t``: the plant runs on its own ticks
            t0 + k / rate_hz and, when ``t`` is not that grid, the results are
            interpolated back onto ``t`` (linearly).
        """
        t_in = np.asarray(t, dtype=np.float64)
        ticks, qc, qdc, qddc = resample_command(t_in, q, qd, qdd, self.rate_hz)
        n = len(self.joint_names)
        if qc.shape[1] != n:
            raise ValueError(f"the command has {qc.shape[1]} joints; the robot {self.robot.name} has {n}")
        lag = self.latency_ticks
        q0 = qc[0] if start is None else np.asarray(start, dtype=np.float64).reshape(n)
        v0 = qdc[0] if start_velocity is None else np.asarray(start_velocity, dtype=np.float64).reshape(n)
        # what acts at tick k is the command of tick k - lag (the start pose, at rest, before)
        qa = np.vstack([np.repeat(q0[None], lag, 0), qc])[: ticks.size]
        qda = np.vstack([np.zeros((lag, n)), qdc])[: ticks.size]
        qdda = np.vstack([np.zeros((lag, n)), qddc])[: ticks.size]
        ff = self._inverse(qa, qda, qdda)
        if self.plant is None or self.plant_kind == "ideal":
            qm, qdm, effort = qa.copy(), qda.copy(), ff
        else:
            p = self.plant
            ctrl = np.empty((ticks.size, p.model.nu))
            ctrl[:, : p.n] = qa + (p.kd * qda + ff) / p.kp
            ctrl[:, p.n:] = p.hold
            mujoco.mj_resetData(p.model, self._data)
            self._set_state(self._data, q0, v0)
            spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
            state0 = np.empty(mujoco.mj_stateSize(p.model, spec))
            mujoco.mj_getState(p.model, self._data, state0, spec)
            states, sensors = rollout.rollout(p.model, self._data, state0[None], ctrl[None])
            qpos = states[0, :, 1: 1 + p.model.nq]
            qvel = states[0, :, 1 + p.model.nq: 1 + p.model.nq + p.model.nv]
            qm = np.vstack([q0[None], qpos[:-1, p.qpos_index]])
            qdm = np.vstack([v0[None], qvel[:-1, p.dof_index]])
            effort = sensors[0, :, : p.n].copy()
            self.reset(qpos[-1, p.qpos_index], qvel[-1, p.dof_index])
        if ticks.size != t_in.size or not np.array_equal(ticks, t_in):  # back onto the caller's times
            ticks, (qc, qdc, qm, qdm, effort) = t_in.copy(), _interp_rows(ticks, t_in, qc, qdc, qm, qdm, effort)
        if self.noise_std > 0:
            qm = qm + self._rng.normal(0.0, self.noise_std, qm.shape)
        return Tracking(t=ticks, q_cmd=qc, qd_cmd=qdc, q=qm, qd=qdm, effort=effort,
                        effort_limits=self.effort_limits.copy(), joint_names=self.joint_names)

    # -------------------------------------------------------------- helpers
    def _set_state(self, data: mujoco.MjData, q: FloatArray, qd: FloatArray) -> None:
        assert self.plant is not None
        data.qpos[self.plant.qpos_index] = q
        data.qvel[self.plant.dof_index] = qd

    def _inverse(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
        """Inverse dynamics τ (K, n), N·m, of K states; NaN without a dynamic model."""
        if self.plant is None:
            return np.full(q.shape, np.nan)
        p, d = self.plant, self._inv
        out = np.empty(q.shape)
        for k in range(q.shape[0]):  # mj_inverse takes one state; ~5 µs each
            d.qpos[p.qpos_index] = q[k]
            d.qvel[p.dof_index] = qd[k]
            d.qacc[p.dof_index] = qdd[k]
            mujoco.mj_inverse(p.model, d)
            out[k] = d.qfrc_inverse[p.dof_index]
        return out
