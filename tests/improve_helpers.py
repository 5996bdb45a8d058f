"""Synthetic WAM primitives for the task and improve tests (no data files needed)."""

from __future__ import annotations

import numpy as np

from app.core import Primitive

JOINTS = ("j1_base_yaw", "j2_shoulder_pitch", "j3_upper_arm_twist", "j4_elbow", "j5_wrist_yaw",
          "j6_wrist_pitch", "j7_wrist_twist")
HOME = np.array([1.0, -0.2, -0.1, 1.8, -1.57, 0.1, 0.3])


def wam_primitive(k: int = 8, seed: int = 0, *, coupling: str = "joint", d: int = 2, duration: float = 1.0,
                  t_start: float = 0.0) -> Primitive:
    """A smooth movement around the WAM's home posture, with a ranking (order = by |θ| row norm)."""
    rng = np.random.default_rng(seed)
    n = len(JOINTS)
    c = np.linspace(t_start + 0.1 * duration, t_start + 0.9 * duration, k)
    if coupling == "joint":
        centers = np.tile(c, (n, 1))
        theta = 0.3 * rng.standard_normal((k, n))
        intercepts = HOME[:, None].copy()
        method = "lsdp"
    else:
        centers = np.tile(c, (n, 1)) + 0.01 * duration * rng.standard_normal((n, k))
        theta = 0.3 * rng.standard_normal((k, d))
        intercepts = np.tile(HOME[:, None], (1, d))
        method = "clsdp"
    widths = np.full((n, k), (0.08 * duration) ** 2)
    order = [int(i) for i in np.argsort(-np.linalg.norm(theta, axis=1))]
    ranking = {"order": order, "entry_lambda1": [float(10.0 / (i + 1)) for i in range(k)], "source": "test",
               "contribution_order": order[::-1]}
    return Primitive(method=method, joint_names=JOINTS, t_start=t_start, t_end=t_start + duration, lambda1=0.1,
                     lambda2=1e-6, centers=centers, widths=widths, theta=theta, intercepts=intercepts,
                     coupling=coupling, ranking=ranking)
