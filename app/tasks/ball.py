"""Ball flight of the serve, vectorised over a batch of rollouts (table frame).

Everything here is in the table's frame (origin at the centre of the playing
surface, x along the length away from the robot, y across, z up; see
:attr:`app.robots.Table.pose`). Per rollout and time step Δt (the rollout
grid's), with the ball's centre P and velocity V:

1. **On the holder** the ball's centre is the holder frame's origin. It leaves
   when the contact can no longer push: ``(a_h − g)·n < 0``, with a_h the
   holder's acceleration (given: from the joints' q, q̇, q̈, see
   :mod:`app.tasks.solver`; else central differences on the grid), g = (0, 0, −g)
   and n the holder's support normal (the holder-frame direction that points
   up at the primitive's start, where the ball rests; for an upward normal
   this is "a_h·n falls below −g"). It leaves with the holder's velocity.
2. **Flight** (semi-implicit Euler): ``V ← V + Δt (g − k_d |V| V)``,
   ``P ← P + Δt V`` (quadratic air drag, k_d [1/m]).
3. **Racket hit** while the primitive runs: the centre within a ball radius
   of the racket plane (normal: the racket frame's z axis), approaching it,
   and within ``racket_radius`` of the racket centre in the plane. The
   normal part of the velocity relative to the racket is reversed and scaled
   by the restitution e_r: ``V ← V − (1 + e_r) ((V − V_r)·n) n``.
4. **Table**: the ball touching the top (z ≤ r, inside the surface, moving
   down) bounces, ``v_z ← −e_t v_z``, ``v_x ← f_x v_x``, ``v_y ← f_y v_y``
   (restitution and friction factors); the first touch on the far half
   (x > 0) is the **landing**. Crossing the net plane (x = 0) below
   ``net_height + r`` within the net's span is a net fault; falling below the
   top outside it, or running out of time, misses the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from numpy.typing import NDArray

from app.core.fit.kernels import _Kernel

__all__ = ["BallParams", "BallOutcome", "simulate_serve", "OUTCOMES"]

FloatArray = NDArray[np.float64]

#: Outcome codes of :class:`BallOutcome` (index → name).
OUTCOMES = ("landed", "net", "missed table", "missed ball", "not released")
_LANDED, _NET, _MISSED_TABLE, _MISSED_BALL, _NOT_RELEASED = range(5)


@dataclass(frozen=True)
class BallParams:
    """Physical constants of the ball flight (SI units; see the module docstring)."""

    gravity: float
    drag: float
    ball_radius: float
    racket_radius: float
    racket_restitution: float
    table_restitution: float
    table_friction_along: float
    table_friction_across: float
    table_length: float
    table_width: float
    net_height: float
    net_overhang: float
    flight_time: float


@dataclass
class BallOutcome:
    """What happened to the ball in each of B rollouts.

    Attributes
    ----------
    outcome : ndarray of int (B,)
        Index into :data:`OUTCOMES`.
    hit : ndarray of bool (B,)
    hit_time : ndarray (B,)
        [s] on the rollout's axis (NaN without a hit).
    release_time : ndarray (B,)
        [s] (NaN when the ball never leaves the holder).
    landing : ndarray (B, 3)
        Landing point in the table frame [m] (NaN rows without a landing).
    end_point : ndarray (B, 3)
        Where the flight ended (landing, net, the table plane outside the
        table, or the last position) [m], table frame.
    own_bounces : ndarray of int (B,)
        Bounces on the near half before the landing.
    racket_miss : ndarray (B,)
        Closest approach of the ball's centre to the racket centre before a
        hit (or over the whole flight without one) [m].
    path : ndarray (B, K, 3) or None
        Ball centre per step (table frame), when recorded.
    path_t : ndarray (K,) or None
    """

    outcome: NDArray[np.int_]
    hit: NDArray[np.bool_]
    hit_time: FloatArray
    release_time: FloatArray
    landing: FloatArray
    end_point: FloatArray
    own_bounces: NDArray[np.int_]
    racket_miss: FloatArray
    path: FloatArray | None = None
    path_t: FloatArray | None = None


def simulate_serve(t: FloatArray, holder_pos: FloatArray, holder_normal: FloatArray, racket_pos: FloatArray,
                   racket_normal: FloatArray, params: BallParams, *, record: bool = False,
                   holder_motion: tuple[FloatArray, FloatArray] | None = None) -> BallOutcome:
    """Simulate the ball of B serves (module docstring).

    Parameters
    ----------
    t : ndarray (N,)
        Uniform rollout grid [s].
    holder_pos, racket_pos : ndarray (B, N, 3)
        Frame origins in the table frame [m].
    holder_normal : ndarray (B, N, 3)
        The holder's support normal (unit, table frame): the direction the
        ball is pushed along while it rests on the holder.
    racket_normal : ndarray (B, N, 3)
        The racket face's normal (unit, table frame).
    params : BallParams
    record : bool
        Keep the ball's path (for drawing).
    holder_motion : (vel (B, N, 3), acc (B, N, 3)), optional
        The holder's velocity [m/s] and acceleration [m/s²] (table frame);
        without it, central differences of ``holder_pos`` on the grid.

    Returns
    -------
    BallOutcome
    """
    B, N = holder_pos.shape[:2]
    dt = float(t[1] - t[0])
    g = np.array([0.0, 0.0, -params.gravity])
    if holder_motion is None:
        vel_h = np.gradient(holder_pos, dt, axis=1)
        acc_h = np.gradient(vel_h, dt, axis=1)
    else:
        vel_h, acc_h = holder_motion
    push = np.einsum("bni,bni->bn", acc_h - g, holder_normal)
    leaves = push < 0
    released = leaves.any(axis=1)
    k_rel = np.where(released, np.argmax(leaves, axis=1), N)
    vel_r = np.gradient(racket_pos, dt, axis=1)
    n_r = racket_normal

    steps = N + int(np.ceil(params.flight_time / dt))
    consts = np.array([params.gravity, params.drag, params.ball_radius, params.racket_radius,
                       params.racket_restitution, params.table_restitution, params.table_friction_along,
                       params.table_friction_across, params.table_length / 2, params.table_width / 2,
                       params.net_height, params.table_width / 2 + params.net_overhang])
    outcome = np.where(released, _MISSED_BALL, _NOT_RELEASED).astype(np.int64)
    hit_time = np.full(B, np.nan)
    landing = np.full((B, 3), np.nan)
    end_point = np.full((B, 3), np.nan)
    bounces = np.zeros(B, dtype=np.int64)
    miss = np.full(B, np.nan)
    path = np.full((B, steps if record else 1, 3), np.nan)
    flight_kernel(float(t[0]), dt, steps, np.ascontiguousarray(holder_pos), np.ascontiguousarray(vel_h),
                  k_rel.astype(np.int64), np.ascontiguousarray(racket_pos), np.ascontiguousarray(vel_r),
                  np.ascontiguousarray(n_r), consts, bool(record), outcome, hit_time, landing, end_point,
                  bounces, miss, path)
    hit = np.isfinite(hit_time)
    return BallOutcome(outcome=outcome, hit=hit, hit_time=hit_time,
                       release_time=np.where(released, t[np.minimum(k_rel, N - 1)], np.nan),
                       landing=landing, end_point=end_point, own_bounces=bounces,
                       racket_miss=miss,
                       path=path if record else None, path_t=t[0] + dt * np.arange(steps) if record else None)


def _flight_kernel(t0: float, dt: float, steps: int, holder_pos: FloatArray, vel_h: FloatArray,
                   k_rel: NDArray[np.int64], racket_pos: FloatArray, vel_r: FloatArray, n_r: FloatArray,
                   c: FloatArray, record: bool, outcome: NDArray[np.int64], hit_time: FloatArray,
                   landing: FloatArray, end_point: FloatArray, bounces: NDArray[np.int64], miss: FloatArray,
                   path: FloatArray) -> None:
    """The ball of each rollout, one scalar loop per rollout (compiled; module docstring for the physics).

    ``c``: gravity, drag, ball radius, racket radius, racket restitution,
    table restitution, friction along, friction across, half length, half
    width, net height, half net span. Outputs are filled in place; the
    outcome codes are those of :data:`OUTCOMES`.
    """
    g, kd, r, R = c[0], c[1], c[2], c[3]
    e_r, e_t, f_x, f_y = c[4], c[5], c[6], c[7]
    half_l, half_w, net_h, net_span = c[8], c[9], c[10], c[11]
    B, N = holder_pos.shape[0], holder_pos.shape[1]
    for b in range(B):
        k0 = k_rel[b]
        if k0 >= N:
            continue                                   # never released
        px, py, pz = holder_pos[b, k0, 0], holder_pos[b, k0, 1], holder_pos[b, k0, 2]
        vx, vy, vz = vel_h[b, k0, 0], vel_h[b, k0, 1], vel_h[b, k0, 2]
        phase = 1                                      # 1 free before the hit, 2 after, 3 done
        best = math.inf
        for k in range(k0, steps):
            speed = math.sqrt(vx * vx + vy * vy + vz * vz)
            vx = vx + dt * (-kd * speed * vx)
            vy = vy + dt * (-kd * speed * vy)
            vz = vz + dt * (-g - kd * speed * vz)
            old_x = px
            px += dt * vx
            py += dt * vy
            pz += dt * vz
            if phase == 1 and k < N:
                rx, ry, rz = px - racket_pos[b, k, 0], py - racket_pos[b, k, 1], pz - racket_pos[b, k, 2]
                nx, ny, nz = n_r[b, k, 0], n_r[b, k, 1], n_r[b, k, 2]
                s = rx * nx + ry * ny + rz * nz
                d2 = rx * rx + ry * ry + rz * rz
                inplane = math.sqrt(max(d2 - s * s, 0.0))
                vn = (vx - vel_r[b, k, 0]) * nx + (vy - vel_r[b, k, 1]) * ny + (vz - vel_r[b, k, 2]) * nz
                best = min(best, math.sqrt(d2))
                if abs(s) <= r and vn * s < 0 and inplane <= R:
                    vx -= (1 + e_r) * vn * nx
                    vy -= (1 + e_r) * vn * ny
                    vz -= (1 + e_r) * vn * nz
                    side = 1.0 if s >= 0 else -1.0
                    px += (side * r - s) * nx
                    py += (side * r - s) * ny
                    pz += (side * r - s) * nz
                    phase = 2
                    hit_time[b] = t0 + k * dt
                    outcome[b] = 2                     # missed table until it lands
            elif phase == 2:
                if old_x < 0 <= px and pz < net_h + r and abs(py) <= net_span:
                    outcome[b] = 1
                    phase = 3
                elif abs(px) <= half_l and abs(py) <= half_w:
                    if pz <= r and vz < 0:
                        if px > 0:
                            landing[b, 0], landing[b, 1], landing[b, 2] = px, py, 0.0
                            outcome[b] = 0
                            pz = 0.0
                            phase = 3
                        else:
                            vz = -e_t * vz
                            vx = f_x * vx
                            vy = f_y * vy
                            pz = r
                            bounces[b] += 1
                elif pz < r:
                    outcome[b] = 2
                    phase = 3
            if record:
                path[b, k, 0], path[b, k, 1], path[b, k, 2] = px, py, pz
            if phase == 3 or (phase == 1 and k >= N - 1):
                break
        end_point[b, 0], end_point[b, 1], end_point[b, 2] = px, py, pz
        miss[b] = best if best < math.inf else math.nan


flight_kernel = _Kernel(_flight_kernel)
