"""The C++17 header of ``lsdp export --format cpp``: compiled with the system's g++ (strict flags, no
exceptions, an operator new that aborts), it reproduces ``Primitive.evaluate`` to 1e-12 at 10,000 times
over the domain, ends included, for LSDP, cLSDP, DMP and ridge primitives, and holds the end values
outside the domain."""

from __future__ import annotations

from dataclasses import replace

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app.core import DMP, LSDP, CoupledLSDP, RidgeRBF
from app.core.model.primitive import Primitive
from app.data.synthetic import SESSION_MOVES, teach_in_session
from app.export.cpp import cpp_header, namespace_from

GXX = shutil.which("g++")
needs_gxx = pytest.mark.skipif(GXX is None, reason="no g++ on this machine (.ci/run installs it)")

PROGRAM = r"""
#include <cstdio>
#include <cstdlib>
#include <new>
#include "model.hpp"

// the header must not allocate: any operator new aborts the program
void* operator new(std::size_t) { std::abort(); }
void* operator new[](std::size_t) { std::abort(); }
void operator delete(void*) noexcept {}
void operator delete[](void*) noexcept {}
void operator delete(void*, std::size_t) noexcept {}
void operator delete[](void*, std::size_t) noexcept {}

int main() {
  namespace m = NS;
  std::size_t n = 0, demo = 0;
  if (std::scanf("%zu %zu", &n, &demo) != 2) return 2;
  double q[m::n_joints], qd[m::n_joints], qdd[m::n_joints];
  for (std::size_t k = 0; k < n; ++k) {
    double t;
    if (std::scanf("%lf", &t) != 1) return 3;
    m::evaluate(t, demo, q, qd, qdd);
    for (std::size_t i = 0; i < m::n_joints; ++i) std::printf("%.17g %.17g %.17g ", q[i], qd[i], qdd[i]);
    std::printf("\n");
  }
  m::evaluate(0.5 * (m::t_start + m::t_end), demo, q, nullptr, nullptr);  // null derivatives allowed
  std::fprintf(stderr, "%zu %zu %.17g %.17g %s\n", m::n_joints, m::n_demos, m::t_start, m::t_end,
               m::joint_names[m::n_joints - 1]);
  return 0;
}
"""


def _demo(k: int, n: int = 250) -> tuple[np.ndarray, np.ndarray]:
    rec = teach_in_session()
    i = SESSION_MOVES[k].start_index
    return rec.t[i:i + n] - rec.t[i], rec.q[i:i + n]


@pytest.fixture(scope="module")
def primitives() -> dict[str, Primitive]:
    t, q = _demo(0)
    t2, q2 = _demo(1)
    out = {
        "lsdp": LSDP().fit(t, q).primitive_,
        "ridge": RidgeRBF().fit(t, q).primitive_,
        "dmp": DMP().fit(t, q).primitive_,
        "clsdp": CoupledLSDP(max_iter=5).fit(t, [q, q2]).primitive_,
    }
    assert out["clsdp"].n_demos == 2
    # the same model with joints 0 and 3 flipped in the model's signs: the header applies them too
    flipped = out["clsdp"].joint_signs
    flipped[[0, 3]] *= -1.0
    out["clsdp-signs"] = replace(out["clsdp"], signs=flipped)
    return out


def _tolerance(prim: Primitive, t: np.ndarray, derivative: int, want: np.ndarray) -> float:
    """1e-12 relative to the values; for ridge (theta ~ 1e5 of cancelling features) plus the rounding
    bound of a k-term sum, which the Python side's own evaluation has too."""
    tol = 1e-12 * max(1.0, float(np.max(np.abs(want))))
    if prim.method == "ridge":
        tol += 8 * prim.n_features * np.finfo(float).eps * _term_magnitude(prim, t, derivative)
    return tol


def _term_magnitude(prim: Primitive, t: np.ndarray, derivative: int) -> float:
    """max over t and joints of sum_k |theta_k psi_k^(r)(t)|: the scale of the sum's rounding."""
    from app.core.fit.basis import rbf_design

    psi = np.abs(rbf_design(t, prim.centers, prim.widths, derivative))  # (n, N, k)
    return float(np.max(np.einsum("iNk,ki->Ni", psi, np.abs(prim.theta))))


def _compile(header: str, namespace: str, tmp: Path) -> Path:
    (tmp / "model.hpp").write_text(header)
    (tmp / "main.cpp").write_text(PROGRAM.replace("NS", namespace))
    exe = tmp / "main"
    cmd = [GXX, "-std=c++17", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Wconversion",
           "-Werror", "-fno-exceptions", "-fno-rtti", "-o", str(exe), str(tmp / "main.cpp")]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    return exe


def _run(exe: Path, times: np.ndarray, demo: int) -> tuple[np.ndarray, str]:
    text = f"{len(times)} {demo}\n" + "\n".join(repr(float(t)) for t in times) + "\n"
    res = subprocess.run([str(exe)], input=text, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    values = np.array(res.stdout.split(), dtype=np.float64).reshape(len(times), -1, 3)
    return values, res.stderr


@needs_gxx
@pytest.mark.parametrize("method", ["lsdp", "clsdp", "clsdp-signs", "dmp", "ridge"])
def test_header_matches_python(method: str, primitives: dict[str, Primitive], tmp_path: Path) -> None:
    prim = primitives[method]
    header = cpp_header(prim, namespace="lab::serve_1", source="serve.json")
    exe = _compile(header, "lab::serve_1", tmp_path)
    times = np.linspace(prim.t_start, prim.t_end, 10_000)
    for demo in range(prim.n_demos):
        got, info = _run(exe, times, demo)
        for der in range(3):
            want = prim.evaluate(times, der, demo)
            tol = _tolerance(prim, times, der, want)
            err = float(np.max(np.abs(got[:, :, der] - want)))
            assert err <= tol, (method, demo, der, err, tol)
        assert info.split()[:2] == [str(prim.n_joints), str(prim.n_demos)]
        assert float(info.split()[2]) == prim.t_start and float(info.split()[3]) == prim.t_end
        assert info.split()[4] == prim.joint_names[-1]
    # outside the domain: the end values, zero derivatives
    outside = np.array([prim.t_start - 1.0, prim.t_start - 1e-9, prim.t_end + 1e-9, prim.t_end + 2.0])
    got, _ = _run(exe, outside, 0)
    t_ends = np.array([prim.t_start, prim.t_start, prim.t_end, prim.t_end])
    ends = prim.evaluate(t_ends, 0, 0)
    np.testing.assert_allclose(got[:, :, 0], ends, rtol=0, atol=_tolerance(prim, t_ends, 0, ends))
    assert np.all(got[:, :, 1:] == 0.0)


def test_header_text(primitives: dict[str, Primitive]) -> None:
    prim = primitives["lsdp"]
    text = cpp_header(prim, namespace="serve", source="/data/serve.json")
    for fragment in ("#pragma once", "namespace serve {", "constexpr std::size_t n_joints = 7;",
                     "constexpr std::size_t n_demos = 1;", "constexpr const char* joint_names[n_joints]",
                     "inline void evaluate(double t, std::size_t demo, double* q, double* qd, double* qdd) noexcept",
                     "/data/serve.json", "method lsdp", "duration"):
        assert fragment in text, fragment
    assert "#include <vector>" not in text and "new " not in text.split("#pragma once")[1]
    assert namespace_from("out/serve-14.v2.hpp") == "serve_14"
    assert namespace_from("2024 serve.hpp") == "p_2024_serve"
    assert namespace_from("new.hpp") == "new_primitive"
    for bad in ("1abc", "a-b", "class", "a__b", "_Upper"):
        with pytest.raises(ValueError, match="not a usable C\\+\\+ identifier"):
            cpp_header(prim, namespace=bad)


@needs_gxx
def test_joint_names_are_escaped(primitives: dict[str, Primitive], tmp_path: Path) -> None:
    import dataclasses

    prim = dataclasses.replace(primitives["ridge"],
                               joint_names=('a"b', "c\\d", "é??/", "x\ny", "*/", "f", "g"),
                               notes=["line one\nline two */ // \\"])
    exe = _compile(cpp_header(prim, namespace="odd"), "odd", tmp_path)
    _, info = _run(exe, np.array([0.1]), 0)
    assert info.split()[-1] == "g"


def test_cli_writes_a_header(primitives: dict[str, Primitive], tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli import main

    model = tmp_path / "serve.json"
    model.write_text(primitives["ridge"].to_json())
    out = tmp_path / "my-serve.hpp"
    assert main(["export", str(model), "-o", str(out)]) == 0  # .hpp -> cpp
    text = out.read_text()
    assert "namespace my_serve {" in text and "checked against robot wam7" in text
    assert "q4: -0.9 / 3.1 / 10 / 200" in text  # names q1.. are taken in the robot's order
    assert main(["export", str(model), "--format", "cpp", "-o", str(tmp_path / "x.txt"), "--namespace", "a::b"]) == 0
    assert "namespace a::b {" in (tmp_path / "x.txt").read_text()
    capsys.readouterr()
    assert main(["export", str(model), "--format", "cpp", "-o", str(out), "--namespace", "1x"]) == 1
    assert "not a usable C++ identifier" in capsys.readouterr().err
    assert main(["export", str(model), "--format", "cpp"]) == 1
    assert "--format cpp needs -o" in capsys.readouterr().err
