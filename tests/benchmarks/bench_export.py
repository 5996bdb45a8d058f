"""Figures of the hand-off (issue 13): the whole collision check of a 1 s primitive (target <= 0.5 s),
and the evaluation time per control tick of the generated C++ header (ns per call) for a cLSDP and an
LSDP primitive next to Python's ``Primitive.evaluate``.

Run: ``.venv/bin/python -m pytest -q -s tests/benchmarks/bench_export.py -p no:cacheprovider``
(or ``make bench``).
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from app.core import LSDP, CoupledLSDP
from app.export.collision import check_collisions
from app.export.cpp import cpp_header
from app.robots import get_robot


def test_collision_check_time(serves: list) -> None:
    robot = get_robot("wam7", mount="lab", load_meshes=False)
    times, cold = [], None
    for i, (t, q) in enumerate(serves):
        prim = LSDP().fit(t, q).primitive_
        start = time.perf_counter()
        report = check_collisions(prim, robot)
        elapsed = time.perf_counter() - start
        if cold is None:
            cold = elapsed  # includes reading the collision geometry and building the FCL objects
        else:
            times.append(elapsed)
        assert report.ok
        if i == 0:
            first = report
            fast = check_collisions(dataclasses.replace(prim, theta=prim.theta * 8), robot)
    print(f"\n[bench_export] collision check of a 1 s LSDP primitive (robot_14..18, WAM lab scene): "
          f"first call {cold:.3f} s (builds the FCL objects), then {np.mean(times):.3f} ± {np.std(times):.3f} s "
          f"(max {max(times):.3f} s; target <= 0.5 s); robot_14: {first.n_samples} grid samples "
          f"(step {first.step * 1e3:.2f} ms), {first.n_queries} FCL distance queries over {first.pairs_checked} "
          f"pairs; {first.clearance_text()}")
    print(f"[bench_export] the same primitive x8 (collides): {fast.seconds:.3f} s, {fast.n_samples} samples, "
          f"{fast.n_queries} queries; {fast.summary()}")


BENCH = r"""
#include <chrono>
#include <cstdio>
#include "model.hpp"
int main() {
  namespace m = NS;
  double q[m::n_joints], qd[m::n_joints], qdd[m::n_joints];
  const int ticks = 500000;
  double sink = 0.0;
  for (int rep = 0; rep < 3; ++rep) {
    auto t0 = std::chrono::steady_clock::now();
    for (int k = 0; k < ticks; ++k) {
      double t = m::t_start + (m::t_end - m::t_start) * (k % 1000) / 999.0;
      m::evaluate(t, 0, q, qd, qdd);
      sink += q[0] + qd[1] + qdd[2];
    }
    auto t1 = std::chrono::steady_clock::now();
    std::printf("%.2f\n", std::chrono::duration<double, std::nano>(t1 - t0).count() / ticks);
  }
  std::fprintf(stderr, "%g\n", sink);
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("g++") is None, reason="no g++")
def test_cpp_tick_time(serves: list, tmp_path: Path) -> None:
    t, q = serves[0]
    models = {"LSDP": LSDP().fit(t, q).primitive_,
              "cLSDP": CoupledLSDP().fit(t, [s[1] for s in serves]).primitive_}
    for label, prim in models.items():
        (tmp_path / "model.hpp").write_text(cpp_header(prim, namespace="bench"))
        (tmp_path / "main.cpp").write_text(BENCH.replace("NS", "bench"))
        subprocess.run(["g++", "-std=c++17", "-O2", "-o", str(tmp_path / "bench"), str(tmp_path / "main.cpp")],
                       check=True, cwd=tmp_path)
        out = subprocess.run([str(tmp_path / "bench")], capture_output=True, text=True, check=True).stdout
        ns = min(float(x) for x in out.split())
        one = np.array([0.5 * (prim.t_start + prim.t_end)])
        best = np.inf
        for _ in range(200):
            start = time.perf_counter()
            for der in range(3):
                prim.evaluate(one, der, 0)
            best = min(best, time.perf_counter() - start)
        grid = np.linspace(prim.t_start, prim.t_end, 1000)
        start = time.perf_counter()
        for der in range(3):
            prim.evaluate(grid, der, 0)
        per_sample = (time.perf_counter() - start) / 1000
        print(f"\n[bench_export] C++ header, {label} ({prim.n_features} features x {prim.n_joints} joints, "
              f"{prim.n_demos} demo(s)): {ns:.0f} ns per evaluate(q, qd, qdd) call (g++ -O2, best of 3 x 500k); "
              f"Python Primitive.evaluate q+qd+qdd: {best * 1e6:.0f} us for one time, "
              f"{per_sample * 1e6:.2f} us per time over a 1000-sample grid")
