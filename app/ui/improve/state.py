"""What the Improve tab shows, as plain data (no GUI, no numerics): the task, the ranked list, the curve.

The curve is per rollout — the ``rollout, cost, best_cost`` rows of ``lsdp improve --log`` — from
the ``detail`` of the job's progress entries (:mod:`app.jobs.improve`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["TaskChoice", "ranked_lines", "curve_rows", "curve_arrays", "result_line"]


@dataclass
class TaskChoice:
    """The task being built in the tab.

    Attributes
    ----------
    kind : {"viapoint", "serve"}
    point : list of 3 float
        The via-point (world, m), from the transform control.
    time : float
        Via-point time [s].
    tolerance : float
        [m].
    """

    kind: str = "viapoint"
    point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    time: float = 0.5
    tolerance: float = 0.01

    def to_task(self) -> dict[str, Any]:
        """The task file's object (app.tasks format)."""
        if self.kind == "serve":
            return {"kind": "serve"}
        return {"kind": "viapoint", "frame": "racket", "time": float(self.time),
                "point": [float(x) for x in self.point], "tolerance": float(self.tolerance)}


def ranked_lines(order: list[int], chosen: set[int], centers: list[float], limit: int = 12) -> str:
    """Markdown of the ranked features, the searched ones marked."""
    rows = ["| rank | feature | centre [s] | searched |", "| --- | --- | --- | --- |"]
    for r, f in enumerate(order[:limit], start=1):
        rows.append(f"| {r} | {f} | {centers[f]:.3f} | {'✓' if f in chosen else ''} |")
    if len(order) > limit:
        more = sum(1 for f in order[limit:] if f in chosen)
        rows.append(f"| … | {len(order) - limit} more | | {more or ''} |")
    return "\n".join(rows)


def curve_rows(detail: dict[str, Any] | None) -> list[tuple[int, float, float]]:
    """(rollout, cost, best cost) of one progress entry's ``detail`` (the CSV's rows; NaN: failed / none)."""
    if not detail:
        return []
    first = int(detail.get("first_rollout", 1))
    nan = float("nan")
    costs, best = detail.get("costs") or [], detail.get("best_costs") or []
    return [(first + i, nan if c is None else float(c), nan if b is None else float(b))
            for i, (c, b) in enumerate(zip(costs, best, strict=False))]


def curve_arrays(points: list[tuple[int, float, float]]) -> tuple[list[float], list[float], list[float]]:
    """(rollout, cost, best cost) columns of the live curve; at least two points for uPlot."""
    if not points:
        return [0.0, 1.0], [float("nan")] * 2, [float("nan")] * 2
    xs = [float(r) for r, _, _ in points]
    cs = [float(c) for _, c, _ in points]
    bs = [float(b) for _, _, b in points]
    if len(xs) == 1:
        xs, cs, bs = [xs[0] - 1, xs[0]], [float("nan"), cs[0]], [bs[0], bs[0]]
    return xs, cs, bs


def result_line(prov: dict[str, Any]) -> str:
    """One line on an improve run's outcome from its ``metrics.improvement``."""
    def f(v: Any) -> str:
        return "n/a" if v is None else f"{float(v):.4g}"

    terms = prov.get("best_terms") or {}
    extra = ""
    if prov.get("task_kind") == "serve":
        extra = f"; ball: {terms.get('outcome', '?')}"
        if prov.get("landing") is not None:
            extra += f", landing {', '.join(f'{x:.2f}' for x in prov['landing'][:2])} m"
    elif "distance" in terms:
        extra = f"; distance {100 * float(terms['distance']):.2f} cm"
    solved = prov.get("first_solved")
    return (f"cost {f(prov.get('parent_cost'))} → **{f(prov.get('best_cost'))}** in {prov.get('rollouts')} rollouts"
            f"{extra}" + (f"; solved first at rollout {solved}" if solved else ""))
