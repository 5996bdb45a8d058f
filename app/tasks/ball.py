"""Ball flight of the serve, vectorised over a batch of rollouts (table frame).

Everything here is in the table's frame (origin at the centre of the playing
surface, x along the length away from the robot, y across, z up; see
:attr:`app.robots.Table.pose`). Per rollout and time step Δt (the rollout
grid's), with the ball's centre P and velocity V:

1. **On the holder** the ball's centre is the holder frame's origin. It leaves
   when the contact can no longer push: ``(a_h − g)·n < 0``, with a_h the
   holder's acceleration (central differences on the grid), g = (0, 0, −g)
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

import numpy as np
from numpy.typing import NDArray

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


def simulate_serve(t: FloatArray, holder_pos: FloatArray, holder_rot: FloatArray, racket_pos: FloatArray,
                   racket_rot: FloatArray, params: BallParams, *, record: bool = False) -> BallOutcome:
    """Simulate the ball of B serves (module docstring).

    Parameters
    ----------
    t : ndarray (N,)
        Uniform rollout grid [s].
    holder_pos, racket_pos : ndarray (B, N, 3)
        Frame origins in the table frame [m].
    holder_rot, racket_rot : ndarray (B, N, 3, 3)
        Frame rotations in the table frame.
    params : BallParams
    record : bool
        Keep the ball's path (for drawing).

    Returns
    -------
    BallOutcome
    """
    B, N = holder_pos.shape[:2]
    dt = float(t[1] - t[0])
    g = np.array([0.0, 0.0, -params.gravity])
    # support normal: the holder-frame direction that is up at the start
    n_local = np.einsum("bij,i->bj", holder_rot[:, 0], np.array([0.0, 0.0, 1.0]))      # R0ᵀ ẑ (B, 3)
    normal = np.einsum("bnij,bj->bni", holder_rot, n_local)
    vel_h = np.gradient(holder_pos, dt, axis=1)
    acc_h = np.gradient(vel_h, dt, axis=1)
    push = np.einsum("bni,bni->bn", acc_h - g, normal)
    leaves = push < 0
    released = leaves.any(axis=1)
    k_rel = np.where(released, np.argmax(leaves, axis=1), N)
    vel_r = np.gradient(racket_pos, dt, axis=1)
    n_r = racket_rot[..., 2]                                                             # (B, N, 3)

    steps = N + int(np.ceil(params.flight_time / dt))
    P = np.full((B, 3), np.nan)
    V = np.zeros((B, 3))
    phase = np.where(released, -1, 4)          # -1 waiting on the holder, 1 free, 2 hit, 3/4 done
    outcome = np.where(released, _MISSED_TABLE, _NOT_RELEASED)
    hit_time = np.full(B, np.nan)
    landing = np.full((B, 3), np.nan)
    end_point = np.full((B, 3), np.nan)
    bounces = np.zeros(B, dtype=int)
    miss = np.full(B, np.inf)
    r, R = params.ball_radius, params.racket_radius
    half_l, half_w = params.table_length / 2, params.table_width / 2
    net_span = half_w + params.net_overhang
    path = np.full((B, steps, 3), np.nan) if record else None
    rows = np.arange(B)
    start = int(k_rel.min()) if released.any() else steps
    for k in range(start, steps):
        # release at this step
        new = (phase == -1) & (k_rel == k)
        if new.any():
            P[new] = holder_pos[new, k]
            V[new] = vel_h[new, k]
            phase[new] = 1
        live = (phase == 1) | (phase == 2)
        if not live.any():
            if (phase != -1).all():
                break
            continue
        # flight step (semi-implicit Euler with quadratic drag)
        speed = np.sqrt(np.einsum("bi,bi->b", V, V))
        V_new = V + dt * (g - params.drag * speed[:, None] * V)
        P_new = P + dt * V_new
        old_x = P[:, 0]
        V = np.where(live[:, None], V_new, V)
        P = np.where(live[:, None], P_new, P)
        # racket, while the primitive runs
        if k < N:
            free = phase == 1
            if free.any():
                rel = P - racket_pos[:, k]
                s = np.einsum("bi,bi->b", rel, n_r[:, k])
                inplane = np.sqrt(np.maximum(np.einsum("bi,bi->b", rel, rel) - s * s, 0.0))
                vrel = V - vel_r[:, k]
                vn = np.einsum("bi,bi->b", vrel, n_r[:, k])
                miss = np.where(free, np.minimum(miss, np.linalg.norm(rel, axis=1)), miss)
                hit = free & (np.abs(s) <= r) & (vn * s < 0) & (inplane <= R)
                if hit.any():
                    V[hit] = V[hit] - (1 + params.racket_restitution) * vn[hit, None] * n_r[hit, k]
                    side = np.where(s[hit] >= 0, 1.0, -1.0)
                    P[hit] = P[hit] + (side * r - s[hit])[:, None] * n_r[hit, k]
                    phase[hit] = 2
                    hit_time[hit] = t[k]
        flying = phase == 2
        if flying.any():
            x, y, z = P[:, 0], P[:, 1], P[:, 2]
            crossed = flying & (old_x < 0) & (x >= 0)
            net = crossed & (z < params.net_height + r) & (np.abs(y) <= net_span)
            if net.any():
                outcome[net], phase[net] = _NET, 3
                end_point[net] = P[net]
            on_top = (np.abs(x) <= half_l) & (np.abs(y) <= half_w)
            touch = (phase == 2) & (z <= r) & on_top & (V[:, 2] < 0)
            land = touch & (x > 0)
            if land.any():
                landing[land] = P[land] * np.array([1.0, 1.0, 0.0])
                end_point[land] = landing[land]
                outcome[land], phase[land] = _LANDED, 3
            bounce = touch & ~land
            if bounce.any():
                V[bounce, 2] *= -params.table_restitution
                V[bounce, 0] *= params.table_friction_along
                V[bounce, 1] *= params.table_friction_across
                P[bounce, 2] = r
                bounces[bounce] += 1
            below = (phase == 2) & (z < r) & ~on_top
            if below.any():
                outcome[below], phase[below] = _MISSED_TABLE, 4
                end_point[below] = P[below]
        if k >= N - 1:
            # the racket has stopped: a ball still waiting for a hit has missed it
            gone = phase == 1
            if gone.any():
                outcome[gone], phase[gone] = _MISSED_BALL, 4
                end_point[gone] = P[gone]
        if path is not None:
            path[:, k] = np.where((phase >= 1)[:, None], P, np.nan)
    last = (phase == 2) | (phase == 1)
    end_point[last] = P[last]
    outcome[phase == 1] = _MISSED_BALL
    hit = np.isfinite(hit_time)
    outcome[~hit & released] = _MISSED_BALL
    del rows
    return BallOutcome(outcome=outcome, hit=hit, hit_time=hit_time,
                       release_time=np.where(released, t[np.minimum(k_rel, N - 1)], np.nan),
                       landing=landing, end_point=end_point, own_bounces=bounces,
                       racket_miss=np.where(np.isfinite(miss), miss, np.nan),
                       path=path, path_t=t[0] + dt * np.arange(steps) if record else None)
