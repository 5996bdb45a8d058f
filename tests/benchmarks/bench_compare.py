"""Table 1 of the paper on the real serves robot_14 ... robot_18 (``make bench``).

Prints the rows of :func:`app.core.evaluate.compare.compare` for LSDP (per serve),
cLSDP (the five jointly), DMP, l2-regularised RBF regression and the frontier
(common-λ smoothing spline at LSDP's residual), with velocity and acceleration
norms, residual norms (mean ± std), frontier ratios and times. Figures only:
no timed assertions.
"""

from __future__ import annotations

import time

from app.core.evaluate.compare import compare, format_table
from app.core.evaluate import frontier


def test_table1_on_serves(serves) -> None:
    start = time.perf_counter()
    rows = compare(serves)
    total = time.perf_counter() - start
    print()
    print("Table 1 on robot_14 ... robot_18 (500 x 7 at 500 Hz), default lambdas")
    print(format_table(rows))
    for r in rows:
        lam = "" if r["lambda1"] is None and r["lambda2"] is None else (
            f"  lambda1={r['lambda1']}, lambda2={r['lambda2']}")
        print(f"  {r['method']:9s} per serve residual: "
              + ", ".join(f"{d['residual_norm']:.3f}" for d in r["per_demo"]) + lam)
    print(f"compare() wall time: {total:.2f} s")
    print("frontier at fixed residuals (issue 2: 0.6 -> 451 ± 122, 1.0 -> 377 ± 108):")
    for res in (0.6, 1.0):
        vals = [frontier.frontier(t, q, res) for t, q in serves]
        mean = sum(vals) / len(vals)
        std = (sum((v - mean) ** 2 for v in vals) / len(vals)) ** 0.5
        print(f"  res {res:.1f}: acc {mean:.1f} ± {std:.1f}")
