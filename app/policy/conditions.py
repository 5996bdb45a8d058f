"""Task conditions of demonstrations: what a policy maps to θ.

A *condition* c ∈ R^m describes the task a demonstration solved. Four kinds:

==================  ===================================================  =======
spec                c of a demonstration                                 m
==================  ===================================================  =======
``start``           its first posture q(t0) [rad] (the default)          n
``end``             its last posture q(t_end) [rad]                      n
``frame:NAME@T``    the position of robot frame NAME (a link or a        3
                    named frame such as ``racket``) T seconds after the
                    demonstration's start, by forward kinematics [m]
``FILE.csv``        values given per demonstration, rows                 columns
                    ``demo,c1,c2,…`` (``demo``: the 1-based index or        − 1
                    the demonstration's file name / source)
==================  ===================================================  =======

:func:`parse_condition` reads a spec, :func:`conditions_of` computes the
(d, m) matrix for demonstrations, :func:`read_condition_csv` reads user values.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Condition", "ConditionError", "parse_condition", "conditions_of", "read_condition_csv",
           "parse_context", "KINDS", "MAX_CONDITION_DIMS", "MAX_CSV_BYTES"]

FloatArray = NDArray[np.float64]

KINDS = ("start", "end", "frame", "values")
#: Most dimensions a condition may have (a posture of 64 joints is the largest built-in one).
MAX_CONDITION_DIMS = 64
#: Largest conditions CSV read (one row per demonstration; 1000 demonstrations at most).
MAX_CSV_BYTES = 1 << 20
_AXES = ("x", "y", "z")


class ConditionError(ValueError):
    """A condition that cannot be used: bad spec, wrong length, NaN, unknown demonstration."""


@dataclass(frozen=True)
class Condition:
    """What the task condition of a demonstration is.

    Attributes
    ----------
    kind : {"start", "end", "frame", "values"}
    frame : str or None
        ``kind == "frame"``: the robot frame (link or named frame).
    time : float or None
        ``kind == "frame"``: seconds after the demonstration's start.
    labels : tuple of str
        One name per dimension of c (joint names, ``racket.x`` …, CSV header).
    units : str
        "rad", "m" or "" (user values).
    """

    kind: str
    frame: str | None = None
    time: float | None = None
    labels: tuple[str, ...] = field(default_factory=tuple)
    units: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConditionError(f"condition kind {self.kind!r}: expected one of {KINDS}")
        if self.kind == "frame" and (not self.frame or self.time is None):
            raise ConditionError("a frame condition needs a frame name and a time (frame:NAME@T)")

    @property
    def spec(self) -> str:
        """The spec string (``start``, ``end``, ``frame:racket@0.6``, ``values``)."""
        if self.kind == "frame":
            return f"frame:{self.frame}@{self.time:g}"
        return self.kind

    @property
    def is_posture(self) -> bool:
        """Whether c is a posture the predicted primitive can be made to pass through exactly."""
        return self.kind in ("start", "end")

    def describe(self) -> str:
        """A short human description, e.g. "start posture (7 joints, rad)"."""
        m = len(self.labels)
        if self.kind == "start":
            return f"start posture ({m} joints, rad)"
        if self.kind == "end":
            return f"end posture ({m} joints, rad)"
        if self.kind == "frame":
            return f"position of frame {self.frame!r} {self.time:g} s after the start (x, y, z, m)"
        return f"user values ({m}: {', '.join(self.labels)})"

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "frame": self.frame, "time": self.time, "labels": list(self.labels),
                "units": self.units}


def parse_condition(spec: str) -> Condition:
    """A condition spec: ``start``, ``end`` or ``frame:NAME@T`` (T in seconds after the start).

    A CSV file of user values is not a spec of this kind; see :func:`read_condition_csv`.
    """
    text = spec.strip()
    if text in ("start", "end"):
        return Condition(kind=text)
    if text.startswith("frame:"):
        body = text[len("frame:"):]
        name, at, when = body.rpartition("@")
        if not at or not name.strip():
            raise ConditionError(f"condition {spec!r}: expected frame:NAME@T, e.g. frame:racket@0.6")
        try:
            t = float(when)
        except ValueError:
            raise ConditionError(f"condition {spec!r}: T must be a time in seconds, got {when!r}") from None
        if not math.isfinite(t) or t < 0:
            raise ConditionError(f"condition {spec!r}: T must be a finite time >= 0 s, got {when!r}")
        return Condition(kind="frame", frame=name.strip(), time=t)
    raise ConditionError(f"condition {spec!r}: expected start, end, frame:NAME@T or a .csv file of values")


def conditions_of(condition: Condition, ts: Sequence[FloatArray], qs: Sequence[FloatArray],
                  joint_names: Sequence[str], robot: Any = None) -> tuple[Condition, FloatArray]:
    """The (d, m) conditions of d demonstrations, and the condition with its labels filled in.

    Parameters
    ----------
    condition : Condition
        ``start``, ``end`` or ``frame`` (``values`` come from :func:`read_condition_csv`).
    ts : sequence of ndarray, each (N_j,)
        Times of each demonstration [s].
    qs : sequence of ndarray, each (N_j, n)
        Joint positions [rad].
    joint_names : sequence of str, length n
    robot : app.robots.Robot, optional
        Needed for ``frame`` (forward kinematics: ``robot.fk_path``).

    Returns
    -------
    condition : Condition
        With ``labels`` and ``units``.
    C : ndarray, shape (d, m)
    """
    if condition.kind == "start":
        C = np.array([np.asarray(q, dtype=float)[0] for q in qs])
        return Condition("start", labels=tuple(joint_names), units="rad"), C
    if condition.kind == "end":
        C = np.array([np.asarray(q, dtype=float)[-1] for q in qs])
        return Condition("end", labels=tuple(joint_names), units="rad"), C
    if condition.kind == "frame":
        if robot is None:
            raise ConditionError(f"condition {condition.spec}: needs a robot for forward kinematics "
                                 "(give --robot NAME)")
        T = float(condition.time or 0.0)
        postures = []
        for j, (t, q) in enumerate(zip(ts, qs)):
            t = np.asarray(t, dtype=float)
            q = np.asarray(q, dtype=float)
            span = float(t[-1] - t[0])
            if T > span + 1e-9:
                raise ConditionError(f"condition {condition.spec}: demonstration {j + 1} lasts only "
                                     f"{span:.4g} s; T must be within every demonstration")
            postures.append([np.interp(t[0] + T, t, q[:, i]) for i in range(q.shape[1])])
        try:
            C = np.asarray(robot.fk_path(np.array(postures), condition.frame), dtype=float)
        except (KeyError, ValueError) as exc:
            raise ConditionError(f"condition {condition.spec}: robot {getattr(robot, 'name', '?')!r} "
                                 f"has no frame {condition.frame!r} ({exc})") from None
        labels = tuple(f"{condition.frame}.{a}" for a in _AXES)
        return Condition("frame", frame=condition.frame, time=T, labels=labels, units="m"), C
    raise ConditionError("user values come from a CSV file (read_condition_csv), not from the demonstrations")


def _demo_index(key: str, keys: Sequence[Sequence[str]], row: int, path: str) -> int:
    """Index of the demonstration a CSV row names: a 1-based number, or a file name / source."""
    key = key.strip()
    d = len(keys)
    if key.isdigit():
        k = int(key)
        if not 1 <= k <= d:
            raise ConditionError(f"{path}: row {row}, field 'demo': {key} is not a demonstration "
                                 f"(expected 1 … {d})")
        return k - 1
    hits = [j for j, names in enumerate(keys) if key in names]
    if len(hits) != 1:
        what = "matches no demonstration" if not hits else f"matches {len(hits)} demonstrations"
        shown = ", ".join(names[0] for names in keys[:4] if names)
        raise ConditionError(f"{path}: row {row}, field 'demo': {key!r} {what} (expected a 1-based "
                             f"index or one of: {shown}{' …' if d > 4 else ''})")
    return hits[0]


def read_condition_csv(text: str, demo_keys: Sequence[Sequence[str]], *, path: str = "conditions.csv"
                       ) -> tuple[Condition, FloatArray]:
    """User condition values, one CSV row per demonstration: ``demo,c1,c2,…``.

    Parameters
    ----------
    text : str
        The CSV text. A first row whose value fields are not numbers is a header
        (its names become the labels; default ``c1``, ``c2``, …).
    demo_keys : sequence of sequences of str, length d
        For each demonstration the names a row may use for it besides its
        1-based index (file name, path, source).
    path : str
        Named in the errors.

    Returns
    -------
    condition : Condition
        Kind ``values``.
    C : ndarray, shape (d, m)
        Row j is demonstration j's values (in demonstration order).
    """
    if len(text) > MAX_CSV_BYTES:
        raise ConditionError(f"{path}: {len(text):,} characters, more than the {MAX_CSV_BYTES:,} "
                             "a conditions file may have")
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(io.StringIO(text)))
            if r and any(x.strip() for x in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ConditionError(f"{path}: no rows; expected demo,c1,c2,… with one row per demonstration")
    labels: tuple[str, ...] | None = None
    first = rows[0][1]
    try:
        [float(x) for x in first[1:]]
    except ValueError:
        labels = tuple(x.strip() for x in first[1:])
        rows = rows[1:]
    d = len(demo_keys)
    m = (len(labels) if labels is not None else (len(rows[0][1]) - 1 if rows else 0))
    if m < 1:
        raise ConditionError(f"{path}: expected at least one value column after 'demo' (demo,c1,c2,…)")
    if m > MAX_CONDITION_DIMS:
        raise ConditionError(f"{path}: {m} value columns, at most {MAX_CONDITION_DIMS} are supported")
    C = np.full((d, m), np.nan)
    seen: dict[int, int] = {}
    for row, r in rows:
        if len(r) != m + 1:
            raise ConditionError(f"{path}: row {row} has {len(r) - 1} value(s), expected {m} "
                                 f"(demo,{','.join(labels or [f'c{i + 1}' for i in range(m)])})")
        j = _demo_index(r[0], demo_keys, row, path)
        if j in seen:
            raise ConditionError(f"{path}: row {row} repeats demonstration {j + 1} (first in row {seen[j]})")
        seen[j] = row
        for i, x in enumerate(r[1:]):
            name = labels[i] if labels else f"c{i + 1}"
            try:
                v = float(x)
            except ValueError:
                raise ConditionError(f"{path}: row {row}, field {name!r}: expected a number, "
                                     f"got {x.strip()!r}") from None
            if not math.isfinite(v):
                raise ConditionError(f"{path}: row {row}, field {name!r}: {x.strip()} is not a finite number")
            C[j, i] = v
    missing = [j + 1 for j in range(d) if j not in seen]
    if missing:
        raise ConditionError(f"{path}: no row for demonstration(s) {missing[:8]} of {d}; "
                             "every demonstration needs its condition values")
    cond = Condition("values", labels=labels or tuple(f"c{i + 1}" for i in range(m)), units="")
    return cond, C


def parse_context(text: str, m: int, labels: Sequence[str] = ()) -> FloatArray:
    """A query context ``v1,v2,…`` of exactly ``m`` finite numbers (ConditionError otherwise)."""
    parts = [p for p in text.replace(" ", ",").split(",") if p.strip()]
    if len(parts) != m:
        names = f" ({', '.join(labels)})" if labels else ""
        raise ConditionError(f"context {text!r}: {len(parts)} value(s), this policy's condition has {m}{names}")
    out = np.empty(m)
    for i, p in enumerate(parts):
        try:
            out[i] = float(p)
        except ValueError:
            raise ConditionError(f"context value {i + 1} {p!r}: expected a number") from None
        if not math.isfinite(out[i]):
            raise ConditionError(f"context value {i + 1} {p!r}: expected a finite number")
    return out


def demo_keys_of(sources: Sequence[str]) -> list[tuple[str, ...]]:
    """Names a CSV row may use for each demonstration: its source, base name and stem."""
    out = []
    for s in sources:
        s = str(s or "")
        base = os.path.basename(s.split("#")[0]) if s else ""
        stem = os.path.splitext(base)[0]
        out.append(tuple(dict.fromkeys(x for x in (s, base, stem) if x)))
    return out
