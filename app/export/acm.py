"""The allowed-collision matrix of an arm: which body pairs the self-collision check leaves out, and why.

Built the way MoveIt's Setup Assistant builds its matrix from sampled
postures, with one difference: only pairs that *cannot* be in collision on
the real arm are left out, each with its reason; every other pair is checked.

* ``adjacent``: kinematic neighbours (a body and its parent body, also across
  a body that is only a change of axes or has no geometry,
  :mod:`app.export.bodies`); their shapes meet at the joint.
* ``default``: in contact in the robot's *given* home posture (the real arm
  rests there, so the contact is an artefact of the shapes). Not applied when
  the home posture is only a guess (zeros clipped into the limits, as for an
  ad-hoc ``--urdf`` robot): a guessed posture says nothing about the arm.
* ``always``: in contact in at least :data:`ALWAYS_FRACTION` of uniformly
  sampled postures within the joint limits (shapes that overlap whatever the
  joints do, e.g. a gripper's fingers and its hand).
* ``allowed by the scene``: named in the collision scene's ``allowed_pairs``.

MoveIt also disables "never" in collision pairs to save time; here they stay
checked (the continuous-time check of :mod:`app.export.collision` costs
little on pairs far apart), so a posture the samples missed cannot pass.

:func:`collision_matrix` computes it; ``lsdp robot add`` stores it in the
robot.json (``collision_matrix``: one ``{"a", "b", "reason", "detail"}`` per
pair left out), and :func:`matrix_of` reads it back (or computes it for a
robot without one).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trimesh.collision import CollisionManager

from app.export.bodies import RobotBodies, robot_bodies

FloatArray = NDArray[np.float64]

__all__ = ["ALWAYS_FRACTION", "REASONS", "CollisionMatrix", "SkippedPair", "collision_matrix", "matrix_of",
           "sample_postures"]

#: Fraction of sampled postures in contact above which a pair is "always" in collision (MoveIt: 95 %).
ALWAYS_FRACTION = 0.95
#: Sampled postures of a matrix computed on the fly (``lsdp robot add`` takes ``--samples``, default 2000).
ON_THE_FLY_SAMPLES = 1000
#: The reasons a pair is left out, in the order they are tried.
REASONS = ("adjacent", "default", "always", "allowed by the scene")
#: Range sampled for a joint without position limits (continuous), rad.
_UNLIMITED = np.pi


@dataclass(frozen=True)
class SkippedPair:
    """One body pair the self-collision check leaves out.

    Attributes
    ----------
    bodies : tuple of str
        The two bodies (their first links' names), sorted.
    reason : str
        One of :data:`REASONS`.
    detail : str
        E.g. ``"in contact in 100% of 2000 sampled postures"``.
    """

    bodies: tuple[str, str]
    reason: str
    detail: str = ""

    def __str__(self) -> str:
        return f"{self.bodies[0]} - {self.bodies[1]}: {self.reason}" + (f" ({self.detail})" if self.detail else "")

    def to_dict(self) -> dict[str, str]:
        return {"a": self.bodies[0], "b": self.bodies[1], "reason": self.reason, "detail": self.detail}


@dataclass(frozen=True)
class CollisionMatrix:
    """The pairs left out of a robot's self-collision check.

    Attributes
    ----------
    skipped : tuple of SkippedPair
        Every pair left out, with its reason.
    samples : int
        Sampled postures behind the ``always`` rule (0: not sampled).
    home_given : bool
        Whether the ``default`` rule was applied (a home posture was given).
    home_contacts : tuple of (str, str)
        Non-adjacent pairs in contact in the home posture (``default`` when
        it was given; checked, and worth a better home, when it was guessed).
    """

    skipped: tuple[SkippedPair, ...]
    samples: int = 0
    home_given: bool = False
    home_contacts: tuple[tuple[str, str], ...] = ()

    def reason(self, a: str, b: str) -> str | None:
        """Why pair (a, b) is left out, or None when it is checked."""
        key = tuple(sorted((a, b)))
        for p in self.skipped:
            if p.bodies == key:
                return p.reason
        return None

    def to_json(self) -> list[dict[str, str]]:
        """The robot.json ``collision_matrix`` list."""
        return [p.to_dict() for p in self.skipped]

    @classmethod
    def from_json(cls, data: Any, where: str = "collision_matrix") -> CollisionMatrix:
        """Read a robot.json ``collision_matrix`` list (ValueError naming the entry that is wrong)."""
        if not isinstance(data, list):
            raise ValueError(f"{where}: expected a list of {{\"a\", \"b\", \"reason\"}} objects")
        out = []
        for i, item in enumerate(data):
            if not (isinstance(item, dict) and isinstance(item.get("a"), str) and isinstance(item.get("b"), str)):
                raise ValueError(f"{where}[{i}]: expected {{\"a\": link, \"b\": link, \"reason\": ...}}, got {item!r}")
            reason = str(item.get("reason", ""))
            if reason not in REASONS:
                raise ValueError(f"{where}[{i}]: reason {reason!r} unknown, expected one of {', '.join(REASONS)}")
            a, b = sorted((item["a"], item["b"]))
            out.append(SkippedPair((a, b), reason, str(item.get("detail", ""))))
        return cls(tuple(out))


def sample_postures(robot: Any, n: int, seed: int = 0) -> FloatArray:
    """``n`` postures drawn uniformly within the joint limits (±π where unlimited), shape (n, n_joints), rad."""
    lo = np.where(np.isfinite(robot.lower), robot.lower, -_UNLIMITED)
    hi = np.where(np.isfinite(robot.upper), robot.upper, _UNLIMITED)
    return np.random.default_rng(seed).uniform(lo, hi, size=(int(n), robot.n_joints))


def _contacts(model: RobotBodies, tf: FloatArray) -> list[set[frozenset[str]]]:
    """Non-adjacent body pairs in contact at each posture; ``tf`` (B, N, 4, 4) from :meth:`RobotBodies.transforms`.

    One FCL manager per body and one query per pair: adjacent pairs (always touching at their joint, and
    left out anyway) never reach the narrow phase, which makes this ~100x faster on detailed meshes than
    one manager's internal check (Kinova j2s6s200: 0.3 ms against 60 ms per posture).
    """
    managers = []
    for body in model.bodies:
        manager = CollisionManager()
        for j, (_, mesh) in enumerate(body.pieces):
            manager.add_object(str(j), mesh)
        managers.append(manager)
    moving = [b.moving for b in model.bodies]
    pairs = [(i, j) for i in range(len(model.bodies)) for j in range(i + 1, len(model.bodies))
             if (moving[i] or moving[j])
             and frozenset((model.bodies[i].name, model.bodies[j].name)) not in model.adjacent]
    out = []
    for k in range(tf.shape[1]):
        for i, body in enumerate(model.bodies):
            for j in range(len(body.pieces)):
                managers[i].set_transform(str(j), tf[i, k])
        out.append({frozenset((model.bodies[i].name, model.bodies[j].name)) for i, j in pairs
                    if managers[i].in_collision_other(managers[j])})
    return out


def collision_matrix(robot: Any, *, samples: int = 2000, home_given: bool = True, seed: int = 0,
                     always: float = ALWAYS_FRACTION) -> CollisionMatrix:
    """Compute a robot's allowed-collision matrix (see the module docstring).

    Parameters
    ----------
    robot : app.robots.Robot
        Needs ``<collision>`` geometry (ValueError otherwise, from
        :func:`app.export.bodies.robot_bodies`).
    samples : int
        Postures sampled uniformly within the limits for the ``always`` rule.
    home_given : bool
        Whether ``robot.home`` is a real rest posture (then pairs in contact
        there are ``default``); False for a guessed home.
    seed : int
        Of the sampling (the matrix is reproducible).
    always : float
        Fraction of samples in contact that makes a pair ``always``.

    Returns
    -------
    CollisionMatrix
    """
    model = robot_bodies(robot)
    skipped: dict[frozenset[str], SkippedPair] = {}

    def leave_out(key: frozenset[str], reason: str, detail: str) -> None:
        if key not in skipped:
            a, b = sorted(key)
            skipped[key] = SkippedPair((a, b), reason, detail)

    for key in sorted(model.adjacent, key=sorted):
        leave_out(key, "adjacent", "kinematic neighbours")
    home = np.asarray(robot.home, dtype=np.float64).reshape(1, -1)
    at_home = sorted(_contacts(model, model.transforms(robot, home))[0], key=sorted)
    if home_given:
        for key in at_home:
            leave_out(key, "default", "in contact in the home posture")
    if samples > 0:
        q = sample_postures(robot, samples, seed)
        counts: dict[frozenset[str], int] = {}
        for chunk in range(0, samples, 500):
            tf = model.transforms(robot, q[chunk:chunk + 500])
            for pairs in _contacts(model, tf):
                for key in pairs:
                    counts[key] = counts.get(key, 0) + 1
        for key, c in sorted(counts.items(), key=lambda kv: sorted(kv[0])):
            if c >= always * samples:
                leave_out(key, "always", f"in contact in {100.0 * c / samples:.0f}% of {samples} sampled postures")
    fixed = {b.name for b in model.bodies if not b.moving}
    kept = [p for k, p in skipped.items() if not k <= fixed]  # two fixed bodies are never checked anyway
    return CollisionMatrix(tuple(sorted(kept, key=lambda p: (REASONS.index(p.reason), p.bodies))),
                           samples=int(samples), home_given=home_given,
                           home_contacts=tuple(tuple(sorted(k)) for k in at_home))  # type: ignore[misc]


_MATRICES: weakref.WeakKeyDictionary[Any, CollisionMatrix] = weakref.WeakKeyDictionary()


def matrix_of(robot: Any) -> CollisionMatrix:
    """The robot's matrix: its robot.json ``collision_matrix`` (with the adjacent pairs), else computed.

    Computed on the fly (:data:`ON_THE_FLY_SAMPLES` postures, cached per
    Robot object) for a robot without a stored matrix: the WAM, an ad-hoc
    ``--urdf`` arm (whose home is a guess: no ``default`` rule).
    """
    cached = _MATRICES.get(robot)
    if cached is not None:
        return cached
    stored = robot.info.get("collision_matrix")
    if stored is not None:
        matrix = CollisionMatrix.from_json(stored, f"{robot.name}: robot.json collision_matrix")
        model = robot_bodies(robot)
        known = {frozenset(p.bodies) for p in matrix.skipped}
        extra = [SkippedPair(tuple(sorted(k)), "adjacent", "kinematic neighbours")  # type: ignore[arg-type]
                 for k in sorted(model.adjacent, key=sorted) if k not in known]
        matrix = CollisionMatrix(tuple(extra) + matrix.skipped, samples=int(robot.info.get("acm_samples", 0)),
                                 home_given=robot.info.get("home_source", "given") == "given")
    else:
        matrix = collision_matrix(robot, samples=ON_THE_FLY_SAMPLES,
                                  home_given=robot.info.get("home_source", "given") == "given")
    _MATRICES[robot] = matrix
    return matrix
