"""The table-tennis serve task of the paper: toss, hit, bounce, land on the far half.

Task file (every constant a field; defaults from the robot's lab scene,
:class:`app.robots.Table` for its mount, and the lab's ball model)::

    {"kind": "serve",
     "target": [x, y],            # world [m]; default the centre of the far half
     "holder_frame": "holder", "racket_frame": "racket",
     "gravity": 9.802,            # m/s² (the lab's)
     "drag": 0.187,               # k_d [1/m], fitted to ball_*.txt (README)
     "ball_radius": 0.02, "racket_radius": 0.076,                # m
     "racket_restitution": 0.78, "table_restitution": 0.88,      # lab values
     "table_friction_along": 0.72, "table_friction_across": 0.68,  # tangential factors
     "flight_time": 1.5,          # s simulated after the primitive ends
     "own_half_bounce": true,     # a serve bounces on the server's half first
     "penalties": {"missed_ball": 3.0, "missed_table": 1.5, "net": 1.0, "rule": 0.5},
     "table": {...}}              # any field of app.robots.Table

Cost (metres): the landing point's distance to the target; without a landing
the distance of where the flight ended to the target plus ``missed_table`` or
``net``; without a hit ``missed_ball`` plus the closest approach of ball and
racket centre (so the search can still tell a near miss from a far one);
plus ``rule`` for a landing without a bounce on the own half when
``own_half_bounce``; plus the shared terms (:mod:`app.tasks.terms`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.tasks.ball import OUTCOMES, BallOutcome, BallParams, simulate_serve
from app.tasks.solver import Rollout
from app.tasks.spec import COMMON_KEYS, CommonTerms, TaskError, check_keys, demo_of, number, samples_of, vector
from app.tasks.terms import Costs, Scene, common_terms

__all__ = ["ServeSpec", "ServeTask", "FITTED_DRAG"]

FloatArray = NDArray[np.float64]

#: k_d [1/m] fitted to ../shared/data/wam-serves/ball_*.txt by app.tasks.drag.fit_drag (README).
FITTED_DRAG = 0.187

_PENALTIES = {"missed_ball": 3.0, "missed_table": 1.5, "net": 1.0, "rule": 0.5}
_NUMBERS = {"gravity": 9.802, "drag": FITTED_DRAG, "ball_radius": 0.02, "racket_radius": 0.076,
            "racket_restitution": 0.78, "table_restitution": 0.88, "table_friction_along": 0.72,
            "table_friction_across": 0.68, "flight_time": 1.5}


@dataclass(frozen=True)
class ServeSpec:
    """A serve task file, checked (module docstring for the fields and their units)."""

    target: tuple[float, float] | None = None
    holder_frame: str = "holder"
    racket_frame: str = "racket"
    gravity: float = 9.802
    drag: float = FITTED_DRAG
    ball_radius: float = 0.02
    racket_radius: float = 0.076
    racket_restitution: float = 0.78
    table_restitution: float = 0.88
    table_friction_along: float = 0.72
    table_friction_across: float = 0.68
    flight_time: float = 1.5
    own_half_bounce: bool = True
    penalties: dict[str, float] = field(default_factory=lambda: dict(_PENALTIES))
    table: dict[str, Any] = field(default_factory=dict)
    samples: int = 500
    demo: int = 0
    common: CommonTerms = field(default_factory=CommonTerms)
    kind: str = "serve"

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str) -> ServeSpec:
        check_keys(data, COMMON_KEYS | set(_NUMBERS) | {"target", "holder_frame", "racket_frame",
                                                        "own_half_bounce", "penalties", "table"}, where)
        nums = {k: number(data, k, where, v, minimum=0.0) for k, v in _NUMBERS.items()}
        for k in ("gravity", "ball_radius", "racket_radius", "flight_time"):
            if not nums[k] > 0:
                raise TaskError(f"{where}: field '{k}' must be > 0, got {nums[k]!r}")
        for k in ("racket_restitution", "table_restitution", "table_friction_along", "table_friction_across"):
            if nums[k] > 1.0:
                raise TaskError(f"{where}: field '{k}' must be in [0, 1], got {nums[k]!r}")
        pen = data.get("penalties") or {}
        if not isinstance(pen, dict):
            raise TaskError(f"{where}: field 'penalties' must be an object")
        check_keys(pen, set(_PENALTIES), f"{where}, penalties")
        table = data.get("table") or {}
        if not isinstance(table, dict):
            raise TaskError(f"{where}: field 'table' must be an object of app.robots.Table fields")
        own = data.get("own_half_bounce", True)
        if not isinstance(own, bool):
            raise TaskError(f"{where}: field 'own_half_bounce' must be true or false, got {own!r}")
        frames = {}
        for k in ("holder_frame", "racket_frame"):
            v = data.get(k, k.split("_")[0])
            if not isinstance(v, str) or not v:
                raise TaskError(f"{where}: field '{k}' must be a frame name, got {v!r}")
            frames[k] = v
        return cls(target=vector(data, "target", where, 2), own_half_bounce=own,  # type: ignore[arg-type]
                   penalties={k: number(pen, k, f"{where}, penalties", v, minimum=0) for k, v in _PENALTIES.items()},
                   table=dict(table), samples=samples_of(data, where), demo=demo_of(data, where),
                   common=CommonTerms.from_json(data, where), **frames, **nums)  # type: ignore[arg-type]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "holder_frame": self.holder_frame,
                               "racket_frame": self.racket_frame, "own_half_bounce": self.own_half_bounce,
                               "penalties": dict(self.penalties), "samples": self.samples, "demo": self.demo,
                               **{k: getattr(self, k) for k in _NUMBERS}}
        if self.target is not None:
            out["target"] = list(self.target)
        if self.table:
            out["table"] = dict(self.table)
        return {**out, **self.common.to_json()}


class ServeTask:
    """A :class:`ServeSpec` bound to a time grid, the robot's table and the shared scene."""

    def __init__(self, spec: ServeSpec, t: FloatArray, scene: Scene, table: Any) -> None:
        self.spec, self.t, self.scene, self.table = spec, t, scene, table
        pose = table.pose
        self._inv = np.linalg.inv(pose)
        if spec.target is None:
            local = np.array([table.length / 4.0, 0.0, 0.0])
            self.target_world = (pose @ np.r_[local, 1.0])[:3]
        else:
            self.target_world = np.array([spec.target[0], spec.target[1], table.top_z])
        local = (self._inv @ np.r_[self.target_world, 1.0])[:3]
        if not (0 < local[0] <= table.length / 2 and abs(local[1]) <= table.width / 2):
            raise TaskError(f"task: field 'target' {list(self.target_world[:2])} is not on the far half of the "
                            f"table (x along the table {local[0]:.3f} m from the net, expected 0 … "
                            f"{table.length / 2:g}; across {local[1]:.3f} m, expected within ±{table.width / 2:g})")
        self.target_local = np.array([local[0], local[1], 0.0])
        self.params = BallParams(
            gravity=spec.gravity, drag=spec.drag, ball_radius=spec.ball_radius, racket_radius=spec.racket_radius,
            racket_restitution=spec.racket_restitution, table_restitution=spec.table_restitution,
            table_friction_along=spec.table_friction_along, table_friction_across=spec.table_friction_across,
            table_length=table.length, table_width=table.width, net_height=table.net_height,
            net_overhang=table.net_overhang, flight_time=spec.flight_time)
        self.frames = tuple(dict.fromkeys((spec.holder_frame, spec.racket_frame)))
        #: frames whose velocity and acceleration the solver computes from q, q̇, q̈: the holder's
        self.moving = (spec.holder_frame,)

    @property
    def kind(self) -> str:
        return "serve"

    def ball(self, r: Rollout, *, record: bool = False) -> BallOutcome:
        """The ball's outcome of each rollout (table frame)."""
        R, c = self._inv[:3, :3], self._inv[:3, 3]
        h_rot, h_pos = r.frames[self.spec.holder_frame]
        r_rot, r_pos = r.frames[self.spec.racket_frame]
        # the holder's support normal: the holder-frame direction that is up (world z) at the start
        n_holder = h_rot[:, 0, 2, :]                                         # R0ᵀ ẑ (B, 3)
        normal = (h_rot * n_holder[:, None, None, :]).sum(axis=-1) @ R.T     # (B, N, 3), table frame
        out = [h_pos @ R.T + c, normal, r_pos @ R.T + c, r_rot[..., 2] @ R.T]
        motion = r.motion.get(self.spec.holder_frame)
        if motion is not None:
            out += [motion[0] @ R.T, motion[1] @ R.T]
        if r.failed.any():
            out = [np.nan_to_num(a) for a in out]
        return simulate_serve(self.t, out[0], out[1], out[2], out[3], self.params, record=record,
                              holder_motion=(out[4], out[5]) if motion is not None else None)

    def to_world(self, local: FloatArray) -> FloatArray:
        """Table-frame points (..., 3) → world [m]."""
        pose = self.table.pose
        return local @ pose[:3, :3].T + pose[:3, 3]

    def evaluate(self, r: Rollout, *, record: bool = False) -> Costs:
        """Costs of a batch of serves (module docstring)."""
        out = self.ball(r, record=record)
        pen = self.spec.penalties
        end_dist = np.linalg.norm((out.end_point - self.target_local)[:, :2], axis=1)
        landing_dist = np.linalg.norm((out.landing - self.target_local)[:, :2], axis=1)
        oc = out.outcome
        task = np.select(
            [oc == 0, oc == 1, oc == 2],
            [landing_dist, pen["net"] + end_dist, pen["missed_table"] + end_dist],
            default=pen["missed_ball"] + np.nan_to_num(out.racket_miss, nan=1.0))
        rule = np.where((oc == 0) & (out.own_bounces == 0) & self.spec.own_half_bounce, pen["rule"], 0.0)
        total, terms = common_terms(r, self.scene, self.spec.common)
        total = total + task + rule
        total = np.where(r.failed | ~np.isfinite(total), np.nan, total)
        terms = {"landing_distance": landing_dist, "serve": task, "rule_penalty": rule, **terms}
        info: dict[str, Any] = {
            "hit": out.hit, "outcome": np.array([OUTCOMES[i] for i in oc]),
            "landing": self.to_world(out.landing), "hit_time": out.hit_time, "release_time": out.release_time,
            "own_bounces": out.own_bounces}
        if record and out.path is not None:
            info["ball_path"] = self.to_world(out.path)
            info["ball_path_t"] = out.path_t
        return Costs(total=total, terms=terms, info=info)

    def goal_tolerance(self) -> float:
        return 0.1

    def solved(self, costs: Costs) -> NDArray[np.bool_]:
        """Serves that land within 10 cm of the target."""
        return np.asarray(costs.info["outcome"] == "landed") & (costs.terms["landing_distance"] <= 0.1)


def table_for(robot: Any, overrides: dict[str, Any]) -> Any:
    """The robot's lab table (``Table.for_mount``) with the task's overrides."""
    from app.robots.table import Table

    mount = robot.mount or "lab"
    try:
        base = Table.for_mount(mount)
    except ValueError:
        base = Table()
    if not overrides:
        return base
    try:
        return replace(base, **{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    except (TypeError, ValueError) as exc:
        raise TaskError(f"task: field 'table': {exc}") from None
