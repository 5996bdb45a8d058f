"""The :class:`Robot`: a yourdfpy model plus its joints in recording order, limits and frames.

Forward kinematics is yourdfpy's model: :meth:`Robot.fk_path` composes the
parsed joint origins and axes batched over a whole trajectory
(:mod:`app.robots.kinematics`), and agrees with ``URDF.update_cfg`` /
``URDF.get_transform`` to machine precision. Robots are made by
:func:`app.robots.get_robot` / :func:`app.robots.load_robot`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yourdfpy
from numpy.typing import ArrayLike, NDArray

from app.robots.kinematics import FrameChain, compile_chain
from app.robots.urdf_file import load_urdf_model

FloatArray = NDArray[np.float64]

__all__ = ["Robot"]


@dataclass(eq=False)
class Robot:
    """A robot arm: a yourdfpy model plus the metadata the project uses.

    Attributes
    ----------
    name : str
        Short name (``"wam7"`` or the URDF's robot name).
    urdf_path : Path
        The URDF file.
    urdf : yourdfpy.URDF
        The loaded model (with its visual scene for viser's ``ViserUrdf``).
        ``ViserUrdf.update_cfg`` mutates it: give a second viewer (the ghost)
        its own copy from :meth:`fresh_urdf`.
    joint_names : tuple of str, length n
        Joint names in recording order (the columns of ``q``).
    urdf_joint_names : tuple of str, length n
        The URDF joint driven by each column (equal to ``joint_names``
        unless a joint map renamed them).
    home : ndarray, shape (n,)
        Home / rest posture, rad.
    lower, upper : ndarray, shape (n,)
        Position limits, rad (m for prismatic joints); +-inf when unlimited.
    velocity_limits : ndarray, shape (n,)
        Bounds on |q_dot|, rad/s (inf when unknown).
    acceleration_limits : ndarray, shape (n,)
        Bounds on |q_ddot|, rad/s^2 (inf when unknown).
    trace_frame : str
        The link whose path :meth:`fk_path` gives by default (the racket
        centre for the WAM).
    mount : str or None
        ``"lab"`` / ``"upright"`` for the project's robots, else None.
    aliases : dict of str to str
        Other names of the joints (e.g. SL's ``SFE`` ... ``WAA`` and
        ``J1`` ... ``J7``) -> the name in ``joint_names``.
    frames : dict of str to str
        Named frames -> link names (``"racket"``, ``"holder"``, ...).
    postures : dict of str to ndarray
        Named postures, rad.
    info : dict
        Anything else from the metadata (limit sources, lab limits, ...).
    """

    name: str
    urdf_path: Path
    urdf: yourdfpy.URDF
    joint_names: tuple[str, ...]
    urdf_joint_names: tuple[str, ...]
    home: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    acceleration_limits: FloatArray
    trace_frame: str
    mount: str | None = None
    aliases: dict[str, str] = field(default_factory=dict)
    frames: dict[str, str] = field(default_factory=dict)
    postures: dict[str, FloatArray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    _cfg_columns: NDArray[np.intp] = field(init=False, repr=False)
    _cfg_base: FloatArray = field(init=False, repr=False)
    _chains: dict[str, FrameChain] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        names = list(self.urdf.actuated_joint_names)
        dof = [int(i[0]) for i in self.urdf.actuated_dof_indices]
        index = {n: dof[i] for i, n in enumerate(names)}
        self._cfg_columns = np.array([index[n] for n in self.urdf_joint_names], dtype=np.intp)
        # actuated URDF joints no recording column drives stay at 0 (clipped into their limits)
        base = np.zeros(int(self.urdf.num_dofs))
        for joint, col in zip(self.urdf.actuated_joints, dof, strict=True):
            if joint.limit is not None and joint.type != "continuous":
                lo = -np.inf if joint.limit.lower is None else joint.limit.lower
                hi = np.inf if joint.limit.upper is None else joint.limit.upper
                base[col] = float(np.clip(0.0, lo, hi))
        self._cfg_base = base

    @property
    def end_effector(self) -> str:
        """What texts call the tool: robot.json's ``end_effector``, "racket" when a frame is named so, else
        "end effector"."""
        named = self.info.get("end_effector")
        if named:
            return str(named)
        return "racket" if "racket" in self.frames else "end effector"

    # ------------------------------------------------------------------ joints
    @property
    def n_joints(self) -> int:
        """Number of joints n (columns of a recording)."""
        return len(self.joint_names)

    def check_joint_count(self, n: int, source: str = "recording") -> None:
        """Raise ValueError unless ``n`` equals the robot's joint count.

        Parameters
        ----------
        n : int
            Number of joint columns in the data.
        source : str
            What the data is (a file name, ``"recording 3"``, ...), for the message.
        """
        if int(n) != self.n_joints:
            if self.mount is None:  # an ad-hoc --urdf robot: its joint map is the way out
                way = ("pick the URDF joints the columns drive, in column order, with --joint-map "
                       "'joint_a,joint_b,...' (leave out a gripper's finger joints)")
            else:
                from app.robots.meta import available_robots

                way = (f"use the robot the data is for with --robot NAME (available: "
                       f"{', '.join(available_robots())}), or any URDF with --urdf PATH")
            raise ValueError(
                f"{source} has {int(n)} joint column(s) but robot {self.name!r} has "
                f"{self.n_joints} joints ({', '.join(self.joint_names)}); {way}"
            )

    def joint_index(self, name: str) -> int:
        """Column of a joint given its name, URDF name or alias (ValueError if unknown)."""
        if name in self.joint_names:
            return self.joint_names.index(name)
        if name in self.urdf_joint_names:
            return self.urdf_joint_names.index(name)
        if name in self.aliases:
            return self.joint_names.index(self.aliases[name])
        known = list(self.joint_names) + sorted(set(self.aliases) - set(self.joint_names))
        raise ValueError(f"robot {self.name!r} has no joint {name!r}; known names: {', '.join(known)}")

    def limits_for(
        self, names: Sequence[str], source: str = "primitive"
    ) -> tuple[tuple[str, ...], dict[str, NDArray[np.float64]], bool]:
        """The robot's limits in the column order of data named ``names``.

        Used by every limit check (``lsdp export``, the dashboard's Export tab)
        so that a primitive whose joints are the robot's in another order is
        checked against the right joint's limits.

        Parameters
        ----------
        names : sequence of str, length n
            The data's joint names (robot names, URDF names or aliases).
        source : str
            For error messages.

        Returns
        -------
        joint_names : tuple of str
            The robot's names of the n columns.
        limits : dict
            :func:`app.core.evaluate.joint_limits.check_limits` keywords ``lower``, ``upper``
            [rad], ``vel_limits`` [rad/s], ``acc_limits`` [rad/s²], each (n,),
            in the data's column order.
        by_name : bool
            False when the names are not the robot's (e.g. ``q1 …``): the
            columns are then taken in the robot's joint order.

        Raises
        ------
        ValueError
            When the joint count differs from the robot's.
        """
        self.check_joint_count(len(names), source)
        try:
            cols = np.array([self.joint_index(str(n)) for n in names], dtype=np.intp)
            by_name = len(set(cols.tolist())) == len(cols)
        except ValueError:
            by_name = False
        if not by_name:
            cols = np.arange(self.n_joints, dtype=np.intp)
        limits = {
            "lower": np.asarray(self.lower, dtype=np.float64)[cols],
            "upper": np.asarray(self.upper, dtype=np.float64)[cols],
            "vel_limits": np.abs(np.asarray(self.velocity_limits, dtype=np.float64))[cols],
            "acc_limits": np.abs(np.asarray(self.acceleration_limits, dtype=np.float64))[cols],
        }
        return tuple(self.joint_names[c] for c in cols), limits, by_name

    def column_order(self, names: Sequence[str], source: str = "recording") -> NDArray[np.intp]:
        """Indices that put a recording's columns into the robot's joint order.

        Parameters
        ----------
        names : sequence of str, length n
            The recording's column names (robot names, URDF names or aliases).
        source : str
            For error messages.

        Returns
        -------
        ndarray of int, shape (n,)
            ``q[:, order]`` has the columns in ``joint_names`` order.
        """
        self.check_joint_count(len(names), source)
        try:
            cols = [self.joint_index(str(n)) for n in names]
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None
        if len(set(cols)) != len(cols):
            raise ValueError(f"{source}: joint names {list(names)} name the same joint twice")
        order = np.empty(len(cols), dtype=np.intp)
        order[cols] = np.arange(len(cols))
        return order

    def within_limits(self, q: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Per-sample, per-joint test ``lower + margin <= q <= upper - margin``, shape like q."""
        q = self._as_q(q)
        return (q >= self.lower + margin) & (q <= self.upper - margin)

    # -------------------------------------------------------------- kinematics
    def urdf_cfg(self, q: ArrayLike) -> FloatArray:
        """Map joint values in recording order to yourdfpy's actuated order.

        Parameters
        ----------
        q : array_like, shape (n,) or (N, n)
            Joint values, rad.

        Returns
        -------
        ndarray, shape (n_cfg,) or (N, n_cfg)
            For ``URDF.update_cfg`` and ``ViserUrdf.update_cfg``
            (``get_actuated_joint_names()`` order).
        """
        arr = self._as_q(q)
        out = np.broadcast_to(self._cfg_base, arr.shape[:-1] + self._cfg_base.shape).copy()
        out[..., self._cfg_columns] = arr
        return out

    def resolve_frame(self, frame: str | None = None) -> str:
        """Link name of ``frame`` (a link name or a named frame; None = trace frame)."""
        frame = self.trace_frame if frame is None else frame
        return self.frames.get(frame, frame)

    def fk_transforms(self, q: ArrayLike, frame: str | None = None) -> FloatArray:
        """Transforms of a frame over a trajectory, in the URDF's root (world) frame.

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)
            Joint values in recording order, rad.
        frame : str, optional
            Link or named frame; default :attr:`trace_frame`.

        Returns
        -------
        ndarray, shape (N, 4, 4) or (4, 4)
            Homogeneous transforms, metres.
        """
        link = self.resolve_frame(frame)
        chain = self._chains.get(link)
        if chain is None:
            chain = compile_chain(self.urdf, link)
            self._chains[link] = chain
        arr = self._as_q(q)
        out = chain.transforms(self.urdf_cfg(arr.reshape(-1, self.n_joints)))
        return out[0] if arr.ndim == 1 else out

    def fk_path(self, q: ArrayLike, frame: str | None = None) -> FloatArray:
        """Path of a frame's origin over a trajectory (vectorised).

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)
            Joint values in recording order, rad.
        frame : str, optional
            Link or named frame; default :attr:`trace_frame` (racket centre).

        Returns
        -------
        ndarray, shape (N, 3) or (3,)
            Positions in the URDF's root (world) frame, metres.
        """
        return self.fk_transforms(q, frame)[..., :3, 3]

    def fresh_urdf(self, load_meshes: bool = True) -> yourdfpy.URDF:
        """A new, independent yourdfpy model of the same file (e.g. for a ghost viewer)."""
        return load_urdf_model(self.urdf_path, load_meshes=load_meshes)

    def _as_q(self, q: ArrayLike) -> FloatArray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n_joints:
            raise ValueError(
                f"joint values must have shape (N, {self.n_joints}) or ({self.n_joints},) "
                f"for robot {self.name!r}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"joint values for robot {self.name!r} contain NaN or inf")
        return arr
