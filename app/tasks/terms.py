"""The terms every task adds: acceleration, joint-limit margin, collision margin.

All are vectorised over a batch of rollouts (:class:`~app.tasks.solver.Rollout`)
and reported raw (named, per rollout) beside the penalty they add to the cost:

- ``acceleration``: ‖q̈‖_F / ‖q̈_ref‖_F over the rollout grid (1 for the
  parent primitive; dimensionless), cost ``acceleration_weight ×`` it;
- ``joint_limit_margin``: the smallest distance of any joint to its position
  limits over the rollout [rad], negative when a limit is crossed; cost
  ``joint_limit_weight × max(0, joint_limit_margin_wanted − margin)``;
- ``collision_margin``: the smallest height of the checked frame origins
  above the table top (where they are over its footprint) and above the floor
  [m], at about 100 samples of the rollout; cost
  ``collision_weight × max(0, wanted − margin)``. It is a quick
  point-clearance proxy for the search, not the mesh collision check of
  ``lsdp export``, which a result should still pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.tasks.solver import Rollout
from app.tasks.spec import CommonTerms

__all__ = ["Costs", "Scene", "common_terms"]

FloatArray = NDArray[np.float64]


@dataclass
class Costs:
    """Costs of a batch of rollouts.

    Attributes
    ----------
    total : ndarray, shape (B,)
        The cost the search minimises; NaN for a failed rollout.
    terms : dict of str to ndarray (B,)
        Named terms (raw values, units in their docs), including the penalties
        (``*_penalty``) that add up to ``total``.
    info : dict of str to ndarray
        Per-rollout outcomes that are not costs (e.g. ``landing`` (B, 3),
        ``hit`` (B,), ``reached`` (B,)).
    """

    total: FloatArray
    terms: dict[str, FloatArray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def row(self, b: int) -> dict[str, Any]:
        """Rollout ``b``'s cost, terms and info as JSON-ready values (NaN → None)."""
        def clean(v: Any) -> Any:
            a = np.asarray(v)
            if a.ndim == 0:
                x = a.item()
                return None if isinstance(x, float) and not np.isfinite(x) else x
            if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
                return None
            return a.tolist()

        out: dict[str, Any] = {"cost": clean(self.total[b])}
        out.update({k: clean(v[b]) for k, v in self.terms.items()})
        out.update({k: clean(v[b]) for k, v in self.info.items()})
        return out


@dataclass(frozen=True)
class Scene:
    """What the shared terms need of the robot and its surroundings.

    Attributes
    ----------
    lower, upper : ndarray (n,)
        Position limits [rad] in the rollout's joint order.
    acc_ref : float
        ‖q̈_ref‖_F of the parent primitive on the rollout grid [rad/s²].
    table_pose : ndarray (4, 4)
        World-from-table transform (table frame at the top's centre).
    table_size : (float, float)
        Length, width [m].
    floor_z : float
        Floor height in the world [m].
    frames : tuple of str
        The checked frames this robot has.
    """

    lower: FloatArray
    upper: FloatArray
    acc_ref: float
    table_pose: FloatArray
    table_size: tuple[float, float]
    floor_z: float
    frames: tuple[str, ...]


def common_terms(r: Rollout, scene: Scene, opts: CommonTerms) -> tuple[FloatArray, dict[str, FloatArray]]:
    """The shared penalties' sum (B,) and the named terms (module docstring)."""
    acc = np.sqrt(np.einsum("bnj,bnj->b", r.qdd, r.qdd)) / max(scene.acc_ref, 1e-12)
    jl = np.minimum(r.q - scene.lower, scene.upper - r.q).min(axis=(1, 2))
    if scene.frames:
        pts = np.concatenate([r.pos(f) for f in scene.frames], axis=1)          # (B, F·N, 3)
        inv = np.linalg.inv(scene.table_pose)
        local = pts @ inv[:3, :3].T + inv[:3, 3]
        length, width = scene.table_size
        over = (np.abs(local[..., 0]) <= length / 2) & (np.abs(local[..., 1]) <= width / 2)
        above_table = np.where(over, local[..., 2], np.inf)
        above_floor = pts[..., 2] - scene.floor_z
        col = np.minimum(above_table, above_floor).min(axis=1)
    else:
        col = np.full(r.batch, np.inf)
    terms = {
        "acceleration": acc,
        "joint_limit_margin": jl,
        "collision_margin": col,
        "acceleration_penalty": opts.acceleration_weight * acc,
        "joint_limit_penalty": opts.joint_limit_weight * np.maximum(0.0, opts.joint_limit_margin - jl),
        "collision_penalty": opts.collision_weight * np.maximum(0.0, opts.collision_margin - col),
    }
    total = terms["acceleration_penalty"] + terms["joint_limit_penalty"] + terms["collision_penalty"]
    return total, terms
