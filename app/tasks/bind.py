"""A task file bound to a primitive, a robot and a solver: rollout → costs, checked up front.

:func:`bind_task` does every check that can be made before a search starts,
each a :class:`~app.tasks.spec.TaskError` naming what is wrong: a model for
another robot (joint count or names), a frame the robot lacks, a via-point
time outside the primitive's domain, a via-point out of reach (with the
closest reachable point), a target off the far half of the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.tasks.serve import ServeSpec, ServeTask, table_for
from app.tasks.solver import KinematicSolver, SimSolver, make_solver
from app.tasks.spec import TaskError, ViaPointSpec, read_task_json
from app.tasks.terms import Costs, Scene
from app.tasks.viapoint import ViaPointTask, closest_reachable

__all__ = ["TASK_KINDS", "load_task", "bind_task", "TaskProblem"]

FloatArray = NDArray[np.float64]

#: ``kind`` of a task file → its spec type.
TASK_KINDS: dict[str, Any] = {"viapoint": ViaPointSpec, "serve": ServeSpec}


def load_task(source: str | Path | dict[str, Any]) -> ViaPointSpec | ServeSpec:
    """Read and check a task file (path or parsed dict); TaskError naming the file and field."""
    data, where = read_task_json(source)
    kind = data.get("kind")
    if kind not in TASK_KINDS:
        raise TaskError(f"{where}: field 'kind' is {kind!r}, expected one of {', '.join(map(repr, TASK_KINDS))}")
    return TASK_KINDS[kind].from_json(data, where)  # type: ignore[no-any-return]


@dataclass
class TaskProblem:
    """Everything a search needs to cost a batch of joint trajectories.

    Attributes
    ----------
    spec : ViaPointSpec or ServeSpec
    task : ViaPointTask or ServeTask
    solver : KinematicSolver or SimSolver
    robot : Robot
    t : ndarray (N,)
        Rollout grid over the primitive's domain [s].
    order : ndarray of int (n,)
        Primitive columns → robot joint order (``q_robot = q[..., order]``).
    demo : int
        The cLSDP demonstration the task is about.
    parent_costs : Costs
        The parent primitive's costs (batch of one).
    """

    spec: Any
    task: Any
    solver: Any
    robot: Any
    t: FloatArray
    order: NDArray[np.intp]
    demo: int
    parent_costs: Costs | None = None

    def run(self, q: FloatArray, qd: FloatArray, qdd: FloatArray, *, record: bool = False) -> Costs:
        """Costs of (B, N, n) trajectories in the primitive's column order."""
        r = self.rollout(q, qd, qdd)
        if record and isinstance(self.task, ServeTask):
            return self.task.evaluate(r, record=True)
        return self.task.evaluate(r)

    def rollout(self, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> Any:
        """The solver's :class:`~app.tasks.solver.Rollout` of (B, N, n) trajectories (primitive order).

        The clearance frames are posed at about 100 samples over the rollout
        (every ``ceil(N / 100)``-th), the task's own frames at every sample.
        """
        o = self.order
        stride = max(1, -(-self.t.size // 100))
        return self.solver.run(self.t, q[..., o], qd[..., o], qdd[..., o], self.task.frames,
                               self.task.scene.frames, stride, getattr(self.task, "moving", ()))

    def evaluate_primitive(self, prim: Any, *, record: bool = False) -> Costs:
        """Costs of one primitive (a batch of one)."""
        q, qd, qdd = (prim.evaluate(self.t, derivative=d, demo=self.demo)[None] for d in (0, 1, 2))
        return self.run(q, qd, qdd, record=record)


def _robot_order(prim: Any, robot: Any) -> NDArray[np.intp]:
    names = tuple(prim.joint_names)
    if len(names) != robot.n_joints:
        raise TaskError(f"the model has {len(names)} joints ({', '.join(names)}) but robot {robot.name!r} has "
                        f"{robot.n_joints} ({', '.join(robot.joint_names)}): a model for another robot; "
                        "choose its robot (--robot / --urdf)")
    try:
        return robot.column_order(names, "model")
    except ValueError:
        generic = all(n.lower().startswith(("q", "j", "joint")) for n in names)
        if not generic:
            unknown = [n for n in names if n not in robot.joint_names and n not in robot.aliases
                       and n not in robot.urdf_joint_names]
            raise TaskError(f"the model's joints {unknown} are not joints of robot {robot.name!r} "
                            f"({', '.join(robot.joint_names)}): a model for another robot") from None
        return np.arange(robot.n_joints, dtype=np.intp)  # q1 … qn: taken in the robot's order


def bind_task(spec: ViaPointSpec | ServeSpec, prim: Any, robot: Any, *, solver: str = "kinematic",
              plant: Any = None, check_reach: bool = True, seed: int = 0) -> TaskProblem:
    """Bind a task to a primitive and a robot (module docstring for the checks)."""
    if prim.method == "dmp":
        raise TaskError("a DMP primitive has no ranked RBF parameters to improve; use an lsdp, clsdp or ridge model")
    if not 0 <= spec.demo < prim.n_demos:
        raise TaskError(f"task: field 'demo' {spec.demo} is not a demonstration of this model "
                        f"(it encodes {prim.n_demos})")
    order = _robot_order(prim, robot)
    sol: KinematicSolver | SimSolver = make_solver(solver, robot, plant)
    t = np.linspace(prim.t_start, prim.t_end, spec.samples)
    table = table_for(robot, spec.table if isinstance(spec, ServeSpec) else {})
    frames = tuple(f for f in spec.common.collision_frames
                   if f in robot.frames or f in {lk.name for lk in robot.urdf.robot.links})
    wanted = [spec.frame] if isinstance(spec, ViaPointSpec) else [spec.holder_frame, spec.racket_frame]
    for f in wanted:
        sol.kin.check_frame(f)
    qdd = prim.evaluate(t, derivative=2, demo=spec.demo)
    scene = Scene(lower=np.asarray(robot.lower, float), upper=np.asarray(robot.upper, float),
                  acc_ref=float(np.linalg.norm(qdd)), table_pose=table.pose,
                  table_size=(table.length, table.width), floor_z=table.floor_z, frames=frames)
    task: ViaPointTask | ServeTask
    if isinstance(spec, ViaPointSpec):
        task = ViaPointTask(spec, t, scene)
    else:
        task = ServeTask(spec, t, scene, table)
    problem = TaskProblem(spec=spec, task=task, solver=sol, robot=robot, t=t, order=order, demo=spec.demo)
    problem.parent_costs = problem.evaluate_primitive(prim)
    if check_reach and isinstance(spec, ViaPointSpec):
        _check_reach(problem, prim, seed)
    return problem


def _check_reach(problem: TaskProblem, prim: Any, seed: int) -> None:
    spec, robot = problem.spec, problem.robot
    c = problem.parent_costs
    assert c is not None
    if float(c.terms["distance"][0]) <= spec.tolerance:
        return
    when = spec.time if spec.time is not None else float(c.info["at_time"][0])
    q_t = prim.evaluate(np.array([when]), demo=problem.demo)[0][problem.order]
    lo, hi = np.asarray(robot.lower, float), np.asarray(robot.upper, float)
    rng = np.random.default_rng(seed)
    lo_f, hi_f = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    starts = np.vstack([q_t, np.asarray(robot.home, float), rng.uniform(lo_f, hi_f, (6, lo.size))])
    best, dist, _ = closest_reachable(problem.solver.kin, spec.frame, spec.point, starts, lo, hi)
    if dist > spec.tolerance:
        raise TaskError(
            f"task: the via-point {[round(float(x), 4) for x in spec.point]} is out of reach of frame {spec.frame!r} "
            f"of robot {robot.name!r} within its joint limits: the closest reachable point is "
            f"{[round(float(x), 4) for x in best]}, {dist:.3f} m away (tolerance {spec.tolerance:g} m)")
