"""Task files: the JSON a user writes, checked field by field into typed options.

A task file is one JSON object with a ``kind``:

``{"kind": "viapoint", "frame": "racket", "time": T, "point": [x, y, z], "tolerance": r}``
    The frame passes the point at time T [s, the primitive's time axis], or
    anywhere in ``"window": [t0, t1]`` [s] when given; optional
    ``"normal": [x, y, z]`` (the frame's z axis should point along it) with
    ``"normal_weight"`` [cost per rad] (default 0.05). Positions in the
    robot's world frame [m], ``tolerance`` [m] > 0.
``{"kind": "serve", ...}``
    The table-tennis serve (:mod:`app.tasks.serve`; every constant a field).

Every task also takes ``"samples"`` (rollout grid over the primitive's domain,
default 500), ``"demo"`` (which demonstration of a cLSDP primitive, default 0)
and the shared terms' ``"weights"`` / ``"margins"`` (:class:`CommonTerms`).
Anything else is an error naming the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["TaskError", "CommonTerms", "ViaPointSpec", "read_task_json", "number", "vector", "check_keys"]


class TaskError(ValueError):
    """A task file or task input is unusable; the message names the file/field and what was expected."""


def number(data: dict[str, Any], key: str, where: str, default: float | None = None, *,
           minimum: float | None = None, positive: bool = False, maximum: float | None = None) -> float:
    """A finite number ``data[key]`` (or ``default``), checked against its bounds."""
    if key not in data or data[key] is None:
        if default is None:
            raise TaskError(f"{where}: field '{key}' is missing (expected a number)")
        return float(default)
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise TaskError(f"{where}: field '{key}' must be a finite number, got {v!r}")
    v = float(v)
    if positive and not v > 0:
        raise TaskError(f"{where}: field '{key}' must be > 0, got {v!r}")
    if minimum is not None and v < minimum:
        raise TaskError(f"{where}: field '{key}' must be >= {minimum:g}, got {v!r}")
    if maximum is not None and v > maximum:
        raise TaskError(f"{where}: field '{key}' must be <= {maximum:g}, got {v!r}")
    return v


def vector(data: dict[str, Any], key: str, where: str, size: int, default: Any = None) -> tuple[float, ...] | None:
    """A list of ``size`` finite numbers ``data[key]`` (or ``default``)."""
    v = data.get(key, default)
    if v is None:
        return None
    if not isinstance(v, (list, tuple)) or len(v) != size or not all(
            not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(float(x)) for x in v):
        raise TaskError(f"{where}: field '{key}' must be a list of {size} finite numbers, got {v!r}")
    return tuple(float(x) for x in v)


def check_keys(data: dict[str, Any], allowed: set[str], where: str) -> None:
    """Refuse keys a task kind does not know (a typo would otherwise be ignored silently)."""
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise TaskError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}; "
                        f"this task kind accepts {', '.join(sorted(allowed))}")


@dataclass(frozen=True)
class CommonTerms:
    """The terms every task adds to its own cost.

    Attributes
    ----------
    acceleration_weight : float
        Cost per unit of the relative acceleration norm ‖q̈‖_F / ‖q̈_ref‖_F
        (ref: the parent primitive's), default 0.005: the parent's own
        smoothness costs 5 mm of via-point distance, doubling it 5 mm more.
    joint_limit_margin : float
        Wanted clearance from the position limits [rad] (default 0.05).
    joint_limit_weight : float
        Cost per rad of clearance missing (default 10).
    collision_margin : float
        Wanted clearance of the arm's points above the table top (over its
        footprint) and the floor [m] (default 0.03).
    collision_weight : float
        Cost per metre of clearance missing (default 10).
    collision_frames : tuple of str
        Robot frames whose origins are checked (default: elbow, wrist,
        racket, holder where the robot names them).
    """

    acceleration_weight: float = 0.005
    joint_limit_margin: float = 0.05
    joint_limit_weight: float = 10.0
    collision_margin: float = 0.03
    collision_weight: float = 10.0
    collision_frames: tuple[str, ...] = ("elbow", "wrist", "racket", "holder")

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str) -> CommonTerms:
        w = data.get("weights") or {}
        m = data.get("margins") or {}
        for name, obj in (("weights", w), ("margins", m)):
            if not isinstance(obj, dict):
                raise TaskError(f"{where}: field '{name}' must be an object")
        check_keys(w, {"acceleration", "joint_limits", "collision"}, f"{where}, weights")
        check_keys(m, {"joint_limits", "collision"}, f"{where}, margins")
        frames = data.get("collision_frames", list(cls.collision_frames))
        if not isinstance(frames, list) or not all(isinstance(f, str) for f in frames):
            raise TaskError(f"{where}: field 'collision_frames' must be a list of frame names")
        d = cls()
        return cls(
            acceleration_weight=number(w, "acceleration", f"{where}, weights", d.acceleration_weight, minimum=0),
            joint_limit_margin=number(m, "joint_limits", f"{where}, margins", d.joint_limit_margin, minimum=0),
            joint_limit_weight=number(w, "joint_limits", f"{where}, weights", d.joint_limit_weight, minimum=0),
            collision_margin=number(m, "collision", f"{where}, margins", d.collision_margin, minimum=0),
            collision_weight=number(w, "collision", f"{where}, weights", d.collision_weight, minimum=0),
            collision_frames=tuple(frames),
        )

    def to_json(self) -> dict[str, Any]:
        return {"weights": {"acceleration": self.acceleration_weight, "joint_limits": self.joint_limit_weight,
                            "collision": self.collision_weight},
                "margins": {"joint_limits": self.joint_limit_margin, "collision": self.collision_margin},
                "collision_frames": list(self.collision_frames)}


COMMON_KEYS = {"kind", "samples", "demo", "weights", "margins", "collision_frames", "name"}


@dataclass(frozen=True)
class ViaPointSpec:
    """A via-point task (module docstring): the frame passes ``point`` at ``time`` or in ``window``.

    Attributes
    ----------
    frame : str
        A robot frame (named frame or link).
    point : tuple of 3 float
        World position [m].
    tolerance : float
        Reached when the distance is at most this [m].
    time : float or None
        When [s]; None with a window.
    window : tuple of 2 float or None
        ``[t0, t1]`` [s]: the closest approach within it counts.
    normal : tuple of 3 float or None
        Wanted direction of the frame's z axis (normalised), or None.
    normal_weight : float
        Cost per rad of normal error.
    samples : int
        Rollout samples over the primitive's domain.
    demo : int
        Demonstration index of a cLSDP primitive.
    common : CommonTerms
    """

    frame: str
    point: tuple[float, float, float]
    tolerance: float
    time: float | None = None
    window: tuple[float, float] | None = None
    normal: tuple[float, float, float] | None = None
    normal_weight: float = 0.05
    samples: int = 500
    demo: int = 0
    common: CommonTerms = field(default_factory=CommonTerms)
    kind: str = "viapoint"

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str) -> ViaPointSpec:
        check_keys(data, COMMON_KEYS | {"frame", "time", "window", "point", "tolerance", "normal", "normal_weight"},
                   where)
        frame = data.get("frame", "racket")
        if not isinstance(frame, str) or not frame:
            raise TaskError(f"{where}: field 'frame' must be a frame name, got {frame!r}")
        point = vector(data, "point", where, 3)
        if point is None:
            raise TaskError(f"{where}: field 'point' is missing (expected [x, y, z] in metres)")
        window = vector(data, "window", where, 2)
        if window is not None and not window[1] > window[0]:
            raise TaskError(f"{where}: field 'window' must be [t0, t1] with t1 > t0, got {list(window)}")
        time = None if data.get("time") is None else number(data, "time", where)
        if time is None and window is None:
            raise TaskError(f"{where}: a via-point needs 'time' [s] or 'window' [t0, t1]")
        normal = vector(data, "normal", where, 3)
        if normal is not None:
            norm = math.sqrt(sum(x * x for x in normal))
            if norm == 0:
                raise TaskError(f"{where}: field 'normal' must be a non-zero vector")
            normal = tuple(x / norm for x in normal)  # type: ignore[assignment]
        return cls(frame=frame, point=point, tolerance=number(data, "tolerance", where, positive=True),  # type: ignore[arg-type]
                   time=time, window=window, normal=normal,  # type: ignore[arg-type]
                   normal_weight=number(data, "normal_weight", where, 0.05, minimum=0),
                   samples=samples_of(data, where), demo=demo_of(data, where),
                   common=CommonTerms.from_json(data, where))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "frame": self.frame, "point": list(self.point),
                               "tolerance": self.tolerance, "samples": self.samples, "demo": self.demo}
        if self.time is not None:
            out["time"] = self.time
        if self.window is not None:
            out["window"] = list(self.window)
        if self.normal is not None:
            out["normal"], out["normal_weight"] = list(self.normal), self.normal_weight
        return {**out, **self.common.to_json()}


def samples_of(data: dict[str, Any], where: str) -> int:
    v = data.get("samples", 500)
    if isinstance(v, bool) or not isinstance(v, int) or not 2 <= v <= 20_000:
        raise TaskError(f"{where}: field 'samples' must be a whole number in 2 … 20000, got {v!r}")
    return int(v)


def demo_of(data: dict[str, Any], where: str) -> int:
    v = data.get("demo", 0)
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise TaskError(f"{where}: field 'demo' must be a demonstration index >= 0, got {v!r}")
    return int(v)


def read_task_json(source: str | Path | dict[str, Any]) -> tuple[dict[str, Any], str]:
    """The task object and a label for messages, from a path or an already parsed dict."""
    if isinstance(source, dict):
        return source, "task"
    path = Path(source)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TaskError(f"{path}: task file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TaskError(f"{path}: cannot read the task file ({exc})") from None
    if len(text) > 1_000_000:
        raise TaskError(f"{path}: {len(text):,} characters is far larger than any task file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TaskError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict):
        raise TaskError(f"{path}: expected a JSON object with a 'kind', got {type(data).__name__}")
    return data, str(path)
