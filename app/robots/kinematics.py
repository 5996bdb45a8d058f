"""Vectorised forward kinematics over a whole trajectory, from a yourdfpy model.

yourdfpy evaluates one configuration at a time (``URDF.update_cfg`` then
``URDF.get_transform``), about a millisecond per sample. The dashboard wants
the racket path of a whole trajectory at once, so this module reads the
kinematic tree that yourdfpy parsed (each joint's ``origin``, ``axis``,
``type`` and ``mimic``) and composes the same per-joint transforms as
yourdfpy does, ``T_joint = origin @ motion(q)``, batched over N samples with
numpy. No robot-specific numbers live here: the chain is whatever the URDF
says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import yourdfpy
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["FrameChain", "compile_chain", "chain_links"]

_FIXED, _REVOLUTE, _PRISMATIC = 0, 1, 2


@dataclass(frozen=True)
class _Step:
    """One factor of the chain: a constant transform, then an optional motion."""

    origin: FloatArray  # (4, 4) constant transform (consecutive fixed joints merged)
    kind: int  # _FIXED, _REVOLUTE or _PRISMATIC
    axis: FloatArray  # (3,) unit axis in the joint frame
    column: int  # index into the actuated configuration vector (-1 if fixed)
    multiplier: float  # mimic multiplier (1 for an actuated joint)
    offset: float  # mimic offset (0 for an actuated joint)


@dataclass(frozen=True)
class FrameChain:
    """The transform chain from the URDF's root link to one frame (link).

    Attributes
    ----------
    frame : str
        The target link name.
    root : str
        The URDF's root link (the frame positions are expressed in).
    steps : tuple of _Step
        The factors, root first.
    n_cfg : int
        Length of the actuated configuration vector the chain reads
        (yourdfpy's ``actuated_joint_names`` order).
    """

    frame: str
    root: str
    steps: tuple[_Step, ...]
    n_cfg: int

    def transforms(self, cfg: FloatArray) -> FloatArray:
        """Root-to-frame transforms for a batch of configurations.

        Parameters
        ----------
        cfg : ndarray, shape (..., n_cfg)
            Actuated joint values in yourdfpy's ``actuated_joint_names``
            order (rad for revolute, m for prismatic joints); any leading
            batch shape, e.g. (N, n_cfg) for a trajectory or (B, N, n_cfg)
            for a batch of rollouts.

        Returns
        -------
        ndarray, shape (..., 4, 4)
            Homogeneous transforms of the frame in the root link (m).
        """
        rot, pos = self.rotations_positions(cfg)
        out = np.zeros(rot.shape[:-2] + (4, 4))
        out[..., :3, :3] = rot
        out[..., :3, 3] = pos
        out[..., 3, 3] = 1.0
        return out

    def rotations_positions(self, cfg: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Rotations (..., 3, 3) and origins (..., 3) [m] of the frame, without the 4 x 4 packing.

        Each revolute factor ``origin @ Rot(axis, q)`` is
        ``O + sin q · (O K) + (1 − cos q) · (O K²)`` with the constant 3 x 3
        products precomputed (K the axis' cross-product matrix); the running
        product is one compiled pass per configuration
        (:mod:`app.robots.fk_kernel`), not a stack of numpy 3 x 3 products.
        """
        cfg = np.asarray(cfg, dtype=np.float64)
        if cfg.ndim < 1 or cfg.shape[-1] != self.n_cfg:
            raise ValueError(
                f"configuration must have shape (N, {self.n_cfg}), got {cfg.shape}"
            )
        from app.robots.fk_kernel import chain_kernel  # numba: compiled on first use

        batch = cfg.shape[:-1]
        flat = np.ascontiguousarray(cfg.reshape(-1, self.n_cfg))
        rot = np.empty((flat.shape[0], 3, 3))
        pos = np.empty((flat.shape[0], 3))
        chain_kernel(flat, *self._arrays(), rot, pos)
        return rot.reshape(batch + (3, 3)), pos.reshape(batch + (3,))

    def _arrays(self) -> tuple[FloatArray, ...]:
        """The chain flattened for :func:`app.robots.fk_kernel.chain_kernel` (built once)."""
        cached = self.__dict__.get("_kernel_arrays")
        if cached is not None:
            return cached  # type: ignore[no-any-return]
        origin = np.array([s.origin[:3, :3] for s in self.steps]).reshape(-1, 3, 3)
        ks = [_cross_matrix(s.axis) for s in self.steps]
        o_k = np.array([o @ k for o, k in zip(origin, ks, strict=True)]).reshape(-1, 3, 3)
        o_k2 = np.array([o @ k @ k for o, k in zip(origin, ks, strict=True)]).reshape(-1, 3, 3)
        arrays = (origin, o_k, o_k2,
                  np.array([s.origin[:3, 3] for s in self.steps]).reshape(-1, 3),
                  np.array([s.kind for s in self.steps], dtype=np.int64),
                  np.array([s.axis for s in self.steps], dtype=np.float64).reshape(-1, 3),
                  np.array([max(s.column, 0) for s in self.steps], dtype=np.int64),
                  np.array([s.multiplier for s in self.steps], dtype=np.float64),
                  np.array([s.offset for s in self.steps], dtype=np.float64))
        object.__setattr__(self, "_kernel_arrays", arrays)  # frozen dataclass: a derived cache
        return arrays

    def positions(self, cfg: FloatArray) -> FloatArray:
        """Frame origins in the root link, shape (..., 3), metres."""
        return self.rotations_positions(cfg)[1]


def _cross_matrix(axis: FloatArray) -> FloatArray:
    """The cross-product matrix K of ``axis`` (3,): ``K @ v = axis x v``."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _axis_angle(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Rotation matrices about a fixed unit ``axis`` (3,) by ``angle`` (N,) rad -> (N, 3, 3)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    k2 = k @ k
    s = np.sin(angle)[:, None, None]
    c = (1.0 - np.cos(angle))[:, None, None]
    return np.eye(3) + s * k + c * k2


def chain_links(urdf: yourdfpy.URDF, frame: str) -> list[yourdfpy.Joint]:
    """The joints from the root link down to ``frame``, root first.

    Raises
    ------
    ValueError
        If ``frame`` is not a link of the URDF.
    """
    link_names = {link.name for link in urdf.robot.links}
    if frame not in link_names:
        raise ValueError(
            f"frame {frame!r} is not a link of robot {urdf.robot.name!r}; "
            f"links are: {', '.join(sorted(link_names))}"
        )
    parent_joint = {joint.child: joint for joint in urdf.robot.joints}
    joints: list[yourdfpy.Joint] = []
    link = frame
    seen = {link}
    while link in parent_joint:
        joint = parent_joint[link]
        joints.append(joint)
        link = joint.parent
        if link in seen:
            raise ValueError(f"robot {urdf.robot.name!r}: kinematic loop through link {link!r}")
        seen.add(link)
    joints.reverse()
    return joints


def compile_chain(urdf: yourdfpy.URDF, frame: str) -> FrameChain:
    """Read the chain root -> ``frame`` from a parsed yourdfpy model.

    Parameters
    ----------
    urdf : yourdfpy.URDF
        The loaded model.
    frame : str
        A link name.

    Returns
    -------
    FrameChain
        Fixed joints are merged into the next constant factor; floating and
        planar joints are treated as fixed at their origin (as yourdfpy's
        forward kinematics does).
    """
    names = list(urdf.actuated_joint_names)
    dof = [int(i[0]) for i in urdf.actuated_dof_indices]
    column_of = {name: dof[i] for i, name in enumerate(names)}
    n_cfg = int(urdf.num_dofs)
    steps: list[_Step] = []
    pending = np.eye(4)
    for joint in chain_links(urdf, frame):
        origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, dtype=float)
        pending = pending @ origin
        if joint.type not in ("revolute", "continuous", "prismatic"):
            continue
        axis = np.array([1.0, 0.0, 0.0]) if joint.axis is None else np.asarray(joint.axis, float)
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise ValueError(f"robot {urdf.robot.name!r}: joint {joint.name!r} has a zero axis")
        if joint.type != "prismatic":
            # rotations use the unit axis; a prismatic joint moves q * axis as
            # written (yourdfpy does not normalise it, and the viewer follows yourdfpy)
            axis = axis / norm
        if joint.mimic is not None:
            if joint.mimic.joint not in column_of:
                # yourdfpy: a mimic of a non-actuated joint sits at its offset
                q0 = np.array([float(joint.mimic.offset or 0.0)])
                motion = np.eye(4)
                if joint.type == "prismatic":
                    motion[:3, 3] = q0[0] * axis
                else:
                    motion[:3, :3] = _axis_angle(axis, q0)[0]
                pending = pending @ motion
                continue
            else:
                mult = 1.0 if joint.mimic.multiplier is None else float(joint.mimic.multiplier)
                off = 0.0 if joint.mimic.offset is None else float(joint.mimic.offset)
                col = column_of[joint.mimic.joint]
        else:
            mult, off, col = 1.0, 0.0, column_of[joint.name]
        kind = _PRISMATIC if joint.type == "prismatic" else _REVOLUTE
        steps.append(_Step(pending, kind, axis, col, mult, off))
        pending = np.eye(4)
    if not steps or not np.allclose(pending, np.eye(4)):
        steps.append(_Step(pending, _FIXED, np.zeros(3), -1, 0.0, 0.0))
    root = urdf.base_link if urdf.base_link is not None else ""
    return FrameChain(frame=frame, root=root, steps=tuple(steps), n_cfg=n_cfg)
