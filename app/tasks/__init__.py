"""Tasks: a rollout's outcome → a cost with named terms (dmpbbo's Task / TaskSolver split).

- :mod:`~app.tasks.spec` — task files (JSON) checked into typed specs, :class:`TaskError`;
- :mod:`~app.tasks.solver` — who performs a batch of rollouts: :class:`KinematicSolver`
  (commanded trajectory + forward kinematics) and :class:`SimSolver` (the simulated WAM);
- :mod:`~app.tasks.terms` — the terms every task adds (acceleration, joint-limit and collision margins);
- :mod:`~app.tasks.viapoint` — a frame passes a point at a time or in a window;
- :mod:`~app.tasks.ball`, :mod:`~app.tasks.serve` — the table-tennis serve (toss, hit, bounce, landing);
- :mod:`~app.tasks.drag` — the air-drag coefficient fitted to recorded ball flights;
- :mod:`~app.tasks.bind` — a task bound to a primitive, a robot and a solver, checked up front;
- :mod:`~app.tasks.check` — ``lsdp task check``.

Layering: tasks sit above :mod:`app.core` and :mod:`app.robots`; :mod:`app.improve` sits above tasks.
"""

from app.tasks.bind import TASK_KINDS, TaskProblem, bind_task, load_task
from app.tasks.serve import FITTED_DRAG, ServeSpec, ServeTask
from app.tasks.solver import SOLVERS, KinematicSolver, Rollout, SimSolver, make_solver
from app.tasks.spec import CommonTerms, TaskError, ViaPointSpec
from app.tasks.terms import Costs
from app.tasks.viapoint import ViaPointTask

__all__ = ["TASK_KINDS", "TaskProblem", "bind_task", "load_task", "FITTED_DRAG", "ServeSpec", "ServeTask",
           "SOLVERS", "KinematicSolver", "Rollout", "SimSolver", "make_solver", "CommonTerms", "TaskError",
           "ViaPointSpec", "Costs", "ViaPointTask"]
