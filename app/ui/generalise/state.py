"""What the Generalise tab knows, without any widget: the cLSDP runs to build on, the fitted
policy, its queries and the demonstrations' condition dots.

Everything numeric is :mod:`app.policy`'s (the fit of the regression, the query,
the posture correction) and the robot's forward kinematics; this module reads
the store and holds the results for the panel.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["CONDITIONS", "GeneraliseState", "clsdp_runs", "keep_primitive"]

#: Condition choices of the tab -> the spec (``None``: typed values per demonstration).
CONDITIONS = {
    "Start posture": "start",
    "End posture": "end",
    "Racket position at T": "frame",
    "Typed values per demonstration": None,
}


def clsdp_runs(store: Any) -> list[tuple[int, str]]:
    """Finished cLSDP runs of ≥ 2 demonstrations, newest first: (run id, label)."""
    out = []
    for r in reversed(store.list_runs("done", history=False)):
        if r.method == "clsdp" and len(r.demo_ids) >= 2 and r.primitive_id is not None:
            name = f" {r.name}" if getattr(r, "name", "") else ""
            out.append((int(r.id), f"#{r.id}{name} · cLSDP on {len(r.demo_ids)} demonstrations"))
    return out


def keep_primitive(store: Any, primitive: Any, *, base_run: int, demo_ids: list[int], context: list[float],
                   spec: str) -> int:
    """Store a queried primitive as a finished run (additive: a run and its primitive); returns the run id."""
    with store.transaction():
        run_id = int(store.create_run(primitive.method, float(primitive.lambda1), float(primitive.lambda2),
                                      list(demo_ids), {"source": "policy", "base_run": int(base_run),
                                                       "condition": spec, "context": [float(v) for v in context]}))
        store.save_primitive(run_id, primitive)
        store.update_run(run_id, status="done", progress=100.0)
    return run_id


@dataclass
class GeneraliseState:
    """The tab's policy and its latest query (thread-safe).

    Attributes
    ----------
    run_id : int or None
        The cLSDP run the policy is fitted on.
    demo_ids : list of int
    policy : app.policy.Policy or None
    query : app.policy.Query or None
        The latest query (what the ghost shows).
    query_ms : float
        How long the latest query took (regression, correction, primitive), ms.
    """

    store: Any
    robot: Any
    run_id: int | None = None
    demo_ids: list[int] = field(default_factory=list)
    policy: Any = None
    query: Any = None
    query_ms: float = 0.0
    lock: threading.RLock = field(default_factory=threading.RLock)

    def fit(self, run_id: int, condition: str | None, estimator: str = "auto", *, frame: str = "racket",
            time_s: float = 0.5, values_text: str = "") -> Any:
        """Fit the policy on run ``run_id``'s cLSDP primitive and demonstrations; returns it."""
        from app.policy.service import PolicyFitOptions, policy_for_fit

        run = self.store.get_run(int(run_id), history=False)
        if run.method != "clsdp":
            raise ValueError(f"run #{run_id} is a {run.method} run; a policy needs a cLSDP run")
        base = self.store.primitive_for_run(int(run_id))
        if base is None:
            raise ValueError(f"run #{run_id} has no primitive yet")
        demos = [self.store.get_demonstration(int(i)) for i in run.demo_ids]
        if condition is None:
            options = PolicyFitOptions(context="values", estimator=estimator, robot=getattr(self.robot, "name", None),
                                       csv_text=values_text, csv_path="the typed values")
        else:
            spec = f"frame:{frame}@{time_s:g}" if condition == "frame" else condition
            options = PolicyFitOptions(context=spec, estimator=estimator, robot=getattr(self.robot, "name", None))
        sources = [getattr(d, "name", "") or getattr(d, "source", "") for d in demos]
        policy = policy_for_fit(base, [d.t for d in demos], [d.q for d in demos], sources, options,
                                robot=self.robot)
        with self.lock:
            self.run_id, self.demo_ids, self.policy, self.query = int(run_id), list(run.demo_ids), policy, None
        return policy

    def ask(self, context: Any) -> Any:
        """Query the policy at ``context`` (extrapolating when asked: the result says where)."""
        from app.policy import query_policy

        with self.lock:
            policy = self.policy
        if policy is None:
            raise ValueError("fit a policy first")
        started = time.perf_counter()
        q = query_policy(policy, np.asarray(context, dtype=float), extrapolate=True)
        with self.lock:
            self.query, self.query_ms = q, 1e3 * (time.perf_counter() - started)
        return q

    def spread(self, k: int = 8) -> np.ndarray:
        """Racket paths of k draws from the latest query's predictive distribution: (k, 100, 3) [m]."""
        q, policy = self.query, self.policy
        if q is None or policy is None or self.robot is None:
            return np.zeros((0, 100, 3))
        qs = policy.samples(q.context, k)
        return np.asarray(self.robot.fk_path(qs.reshape(-1, qs.shape[2])), dtype=float).reshape(k, -1, 3)

    def dots(self) -> np.ndarray:
        """3-D points for the demonstrations' conditions: (d, 3) [m].

        A frame condition is its own position; a posture is drawn where it puts
        the racket (forward kinematics); typed values have no place in the scene
        (an empty array).
        """
        policy = self.policy
        if policy is None:
            return np.zeros((0, 3))
        if policy.condition.kind == "frame":
            return np.asarray(policy.conditions, dtype=float)
        if policy.condition.is_posture and self.robot is not None:
            return np.asarray(self.robot.fk_path(policy.conditions), dtype=float).reshape(-1, 3)
        return np.zeros((0, 3))

    def ranges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Slider bounds and start: the demonstrations' range widened by 25 % each side, and its mean."""
        C = self.policy.conditions
        lo, hi = C.min(axis=0), C.max(axis=0)
        pad = np.maximum(0.25 * (hi - lo), 1e-3)
        return lo - pad, hi + pad, C.mean(axis=0)

    def summary(self) -> str:
        """Markdown: which estimator, why, the held-out errors."""
        p = self.policy
        if p is None:
            return "No policy yet."
        sel = p.selection
        lodo = ", ".join(f"{e} {v['mean']:.3g}" for e, v in sel["lodo"].items())
        how = "picked by leave-one-demonstration-out error" if sel["picked_by"] == "auto" else "as chosen"
        corr = (f"; meets the {p.condition.kind} posture exactly by the least change of the {p.correction}"
                if p.correction else "")
        return (f"**{p.estimator}** policy over the {p.condition.describe()} of {p.n_demos} demonstrations "
                f"({how}; held-out relative residual: {lodo}{corr}).")

    def describe_query(self) -> str:
        """Markdown: the uncertainty of the latest query and whether it extrapolates."""
        q = self.query
        if q is None:
            return ""
        names = self.policy.base.joint_names
        std = ", ".join(f"{n.split('_')[0]} {s:.3f}" for n, s in zip(names, q.std))
        text = f"Predictive std (largest over the movement, rad): {std}. Query {self.query_ms:.1f} ms."
        if q.outside:
            text += " **Extrapolating**: " + "; ".join(o.describe() for o in q.outside[:2])
        return text
