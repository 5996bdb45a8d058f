"""A primitive as a self-contained C++17 header for a real-time controller.

``lsdp export MODEL --format cpp -o serve.hpp [--namespace NAME]`` writes one
header with the primitive's numbers as ``constexpr`` arrays and one function
that evaluates q, q̇, q̈ at a time t: no allocation, no exceptions, nothing
beyond the standard library (``<cmath>``, ``<cstddef>``). Its interface, in
``namespace NAME``::

    constexpr std::size_t n_joints, n_demos;
    constexpr double t_start, t_end;                      // s
    constexpr const char* joint_names[n_joints];
    inline void evaluate(double t, std::size_t demo,
                         double* q, double* qd, double* qdd) noexcept;

``q``, ``qd``, ``qdd`` are arrays of ``n_joints`` (rad, rad/s, rad/s²); ``qd``
and ``qdd`` may be null. ``demo`` selects the demonstration of a cLSDP
primitive (0 otherwise; a larger value is clamped). Outside
``[t_start, t_end]`` (and for a NaN t) the function holds the end values
with zero derivatives.

The RBF methods (LSDP, cLSDP, ridge) evaluate the model-file formula
``q_i(t) = intercepts[i][c] + s_i Σ_k theta[k][c'] ψ(t; μ_ik, σ²_ik)`` with the
analytic derivatives (s_i the joint's sign of a cLSDP model with ``signs``,
else 1), exactly as :meth:`Primitive.evaluate` does (same operations, same
order). A DMP is stored as its rollout on the DMP's own
grid (y, ẏ, ÿ at every ``dt``) with the same quintic Hermite interpolation
between nodes as :func:`app.core.model.rollout.dmp_rollout`, so the controller
reproduces the Python rollout without integrating.

The joint names, the limits the primitive was checked against (with the
check's result), the duration and the model's provenance are in the
header's leading comment.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from app.core.model.primitive import Primitive

__all__ = ["cpp_header", "namespace_from", "CPP_KEYWORDS"]

#: C++ keywords and alternative tokens (not usable as a namespace name).
CPP_KEYWORDS = frozenset("""
alignas alignof and and_eq asm auto bitand bitor bool break case catch char char8_t char16_t char32_t class
compl concept const consteval constexpr constinit const_cast continue co_await co_return co_yield decltype
default delete do double dynamic_cast else enum explicit export extern false float for friend goto if inline
int long mutable namespace new noexcept not not_eq nullptr operator or or_eq private protected public register
reinterpret_cast requires return short signed sizeof static static_assert static_cast struct switch template
this thread_local throw true try typedef typeid typename union unsigned using virtual void volatile wchar_t
while xor xor_eq std
""".split())

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def namespace_from(path: str | Path) -> str:
    """A C++ namespace name from an output file's stem (``serve-14.hpp`` -> ``serve_14``)."""
    stem = Path(path).name.split(".")[0]
    name = re.sub(r"[^A-Za-z0-9_]", "_", stem).strip("_") or "primitive"
    if name[0].isdigit():
        name = f"p_{name}"
    name = re.sub(r"__+", "_", name)
    if name in CPP_KEYWORDS:
        name += "_primitive"
    return name


def _check_namespace(name: str) -> str:
    parts = name.split("::")
    for part in parts:
        if not _IDENT.match(part) or part in CPP_KEYWORDS or "__" in part or re.match(r"_[A-Z]", part):
            raise ValueError(f"--namespace {name!r}: {part!r} is not a usable C++ identifier "
                             "(letters, digits and _, not starting with a digit, not a keyword, no __)")
    return name


def _num(x: float) -> str:
    """A double literal that parses back to exactly ``x`` (Python's shortest repr)."""
    text = repr(float(x))
    if text in ("inf", "-inf", "nan"):
        raise ValueError(f"cannot write the non-finite number {text} into the header")
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def _c_string(s: str) -> str:
    """A C string literal of ``s`` (UTF-8; non-printable and non-ASCII bytes as octal escapes)."""
    out = []
    for byte in s.encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= byte < 127 and ch != "?":  # '?' avoided: trigraph-safe
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def _comment(text: str) -> str:
    """One safe line of a // comment (no newlines, no trailing backslash)."""
    return re.sub(r"[\r\n\t]+", " ", str(text)).rstrip("\\ ")


def _array(values: np.ndarray, indent: str = "    ", per_line: int = 4) -> str:
    """A braced initializer of a 1-D or 2-D array."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim == 1:
        items = [_num(v) for v in values]
        lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
        return "{" + (",\n" + indent + " ").join(lines) + "}"
    rows = [_array(row, indent + "  ", per_line) for row in values]
    return "{\n" + indent + "  " + (",\n" + indent + "  ").join(rows) + "\n" + indent + "}"


def _provenance_lines(prim: Primitive, source: str | None) -> list[str]:
    lines = [f"method {prim.method} (coupling {prim.coupling}), {prim.n_joints} joints, "
             f"{prim.n_demos} demonstration(s), {prim.n_features} feature(s)"]
    if prim.method != "dmp":
        lines.append(f"lambda1 = {prim.lambda1!r}, lambda2 = {prim.lambda2!r} (eq. (1) scale)")
    for i, demo in enumerate(prim.demonstrations):
        keys = ("source", "recording_id", "start", "stop", "n_samples")
        parts = [f"{k} {demo[k]}" for k in keys if demo.get(k) is not None]
        lines.append(f"demonstration {i}: " + (", ".join(parts) or "(no provenance)"))
    for key in ("n_parameters", "residual_norm", "velocity_norm", "acceleration_norm"):
        if key in prim.metrics and isinstance(prim.metrics[key], (int, float)):
            lines.append(f"{key} = {prim.metrics[key]!r}")
    lines += [f"note: {n}" for n in prim.notes]
    digest = hashlib.sha256(prim.to_json().encode("utf-8")).hexdigest()[:16]
    lines.append(f"model file: {source or '(in memory)'}, sha256 {digest}... of its canonical JSON")
    return lines


def _limits_lines(prim: Primitive, check: Any) -> list[str]:
    if check is None:
        return ["limits: not checked when this header was written"]
    return [f"checked against robot {check.robot}:"] + ["  " + line.strip() for line in check.lines()]


def _limit_table(prim: Primitive, limits: dict[str, Sequence[float]] | None) -> list[str]:
    if not limits:
        return []
    lines = ["joint limits used by the check (position lower / upper [rad], |velocity| [rad/s], "
             "|acceleration| [rad/s^2]):"]
    for i, name in enumerate(prim.joint_names):
        vals = [limits.get(k, [float("nan")] * prim.n_joints)[i] for k in ("lower", "upper", "vel_limits",
                                                                           "acc_limits")]
        lines.append(f"  {name}: " + " / ".join(f"{v:g}" for v in vals))
    return lines


def cpp_header(
    primitive: Primitive,
    *,
    namespace: str = "primitive",
    check: Any = None,
    limits: dict[str, Sequence[float]] | None = None,
    source: str | None = None,
) -> str:
    """The C++17 header text of a primitive (see the module docstring).

    Parameters
    ----------
    primitive : Primitive
    namespace : str
        C++ namespace (``a::b`` allowed); must be a usable identifier.
    check : ExportCheck, optional
        The limit / collision check it passed (or was forced past), for the comment.
    limits : dict, optional
        ``lower``, ``upper``, ``vel_limits``, ``acc_limits`` per joint (the
        :meth:`Robot.limits_for` mapping), listed in the comment.
    source : str, optional
        The model file's path, for the provenance comment.

    Returns
    -------
    str
    """
    ns = _check_namespace(namespace)
    prim = primitive
    n, d = prim.n_joints, prim.n_demos
    guard_comment = [
        "Generated by lsdp-studio (`lsdp export --format cpp`). Do not edit: regenerate from the model file.",
        "Self-contained C++17: constexpr data, no allocation, no exceptions, only <cmath> and <cstddef>.",
        "",
        f"Movement primitive, domain t in [{prim.t_start!r}, {prim.t_end!r}] s "
        f"(duration {prim.t_end - prim.t_start:g} s).",
        "evaluate(t, demo, q, qd, qdd): q [rad], qd [rad/s], qdd [rad/s^2], arrays of n_joints (qd, qdd may be",
        "null); outside [t_start, t_end] (or t NaN) the end values are held with zero derivatives; demo is 0",
        "unless the primitive encodes several demonstrations (cLSDP); a larger demo is clamped to n_demos - 1.",
        "",
        "joints (index: name): " + ", ".join(f"{i}: {name}" for i, name in enumerate(prim.joint_names)),
        *_limit_table(prim, limits),
        *_limits_lines(prim, check),
        "",
        "provenance:",
        *_provenance_lines(prim, source),
    ]
    head = "\n".join(("// " + _comment(line)).rstrip() for line in guard_comment)
    names = ",\n    ".join(_c_string(s) for s in prim.joint_names)
    common = f"""{head}
#pragma once

#include <cmath>
#include <cstddef>

namespace {ns} {{

constexpr std::size_t n_joints = {n};
constexpr std::size_t n_demos = {d};
constexpr double t_start = {_num(prim.t_start)};  // s
constexpr double t_end = {_num(prim.t_end)};  // s
constexpr const char* joint_names[n_joints] = {{
    {names}}};
"""
    body = _dmp_body(prim) if prim.method == "dmp" else _rbf_body(prim)
    return common + body + f"\n}}  // namespace {ns}\n"


_EVAL_HEAD = """
inline void evaluate(double t, std::size_t demo, double* q, double* qd, double* qdd) noexcept {
  bool hold = false;
  if (!(t >= t_start)) {  // also NaN
    t = t_start;
    hold = true;
  } else if (t > t_end) {
    t = t_end;
    hold = true;
  }
  if (demo >= n_demos) demo = n_demos - 1;
"""

_EVAL_TAIL = """  if (hold) {
    for (std::size_t i = 0; i < n_joints; ++i) {
      if (qd) qd[i] = 0.0;
      if (qdd) qdd[i] = 0.0;
    }
  }
}
"""


def _rbf_body(prim: Primitive) -> str:
    k = prim.n_features
    column = "demo" if prim.coupling == "demo" else "i"
    intercept = "demo" if prim.coupling == "demo" else "0"
    parts = [f"""
namespace detail {{
constexpr std::size_t n_features = {k};
// intercepts[joint][demo] [rad]
constexpr double intercepts[n_joints][{prim.intercepts.shape[1]}] = {_array(prim.intercepts)};
"""]
    if prim.signs is not None:
        parts.append(f"""// each joint's sign in the model (cLSDP): q_i = intercept + sign_i * sum_j theta_j psi_ij
constexpr double signs[n_joints] = {_array(prim.signs)};
""")
    if k:
        parts.append(f"""// centres mu [s] and 1 / sigma^2 [1/s^2] per joint and feature
constexpr double centers[n_joints][n_features] = {_array(prim.centers)};
constexpr double inv_widths[n_joints][n_features] = {_array(1.0 / prim.widths)};
// theta[feature][{'demo' if prim.coupling == 'demo' else 'joint'}]
constexpr double theta[n_features][{prim.theta.shape[1]}] = {_array(prim.theta)};
""")
    parts.append("}  // namespace detail\n")
    loop = ""
    if k:
        loop = f"""    for (std::size_t j = 0; j < detail::n_features; ++j) {{
      const double d = t - detail::centers[i][j];
      const double inv = detail::inv_widths[i][j];
      const double w = detail::theta[j][{column}] * std::exp(-0.5 * d * d * inv);
      p += w;
      v += -d * inv * w;
      a += (d * d * inv - 1.0) * inv * w;
    }}
"""
    sign = ("    p *= detail::signs[i];\n    v *= detail::signs[i];\n    a *= detail::signs[i];\n"
            if k and prim.signs is not None else "")
    parts.append(_EVAL_HEAD + f"""  for (std::size_t i = 0; i < n_joints; ++i) {{
    double p = 0.0, v = 0.0, a = 0.0;
{loop}{sign}    q[i] = p + detail::intercepts[i][{intercept}];
    if (qd) qd[i] = v;
    if (qdd) qdd[i] = a;
  }}
""" + _EVAL_TAIL)
    return "".join(parts)


def _dmp_body(prim: Primitive) -> str:
    from app.core.model.rollout import _rollout_grid  # the rollout Primitive.evaluate interpolates

    params = prim.dmp
    assert params is not None
    t0 = float(params.get("t_start", 0.0))
    t_last = max(prim.t_end, t0 + float(params["tau"]))
    grid, y, yd, ydd = _rollout_grid(params, t_last)
    m = grid.shape[0]
    dt = float(params["dt"])
    desc = ", ".join(f"{key} {params[key]!r}" for key in ("tau", "alpha_z", "beta_z", "alpha_x", "dt", "substeps"))
    return f"""
namespace detail {{
// The DMP's open-loop rollout on its own grid t0 + dt * m (m = 0 .. n_nodes - 1):
// y [rad], yd [rad/s], ydd [rad/s^2]; between nodes a quintic Hermite interpolation.
// DMP: {_comment(desc)}, {int(params['n_basis']) if 'n_basis' in params else len(params['basis_centers'])} basis functions
constexpr std::size_t n_nodes = {m};
constexpr double t0 = {_num(t0)};
constexpr double dt = {_num(dt)};
constexpr double y[n_nodes][n_joints] = {_array(y)};
constexpr double yd[n_nodes][n_joints] = {_array(yd)};
constexpr double ydd[n_nodes][n_joints] = {_array(ydd)};
// quintic Hermite basis: row b (node value, dt*slope, dt^2*curvature at both ends), column = power of s
constexpr double quintic[6][6] = {{{{1, 0, 0, -10, 15, -6}}, {{0, 1, 0, -6, 8, -3}}, {{0, 0, 0.5, -1.5, 1.5, -0.5}},
                                  {{0, 0, 0, 10, -15, 6}}, {{0, 0, 0, -4, 7, -3}}, {{0, 0, 0, 0.5, -1, 0.5}}}};
}}  // namespace detail
""" + _EVAL_HEAD + """  (void)demo;
  double x = (t - detail::t0) / detail::dt;
  std::size_t m = x > 0.0 ? static_cast<std::size_t>(x) : 0;
  if (m > detail::n_nodes - 2) m = detail::n_nodes - 2;
  const double s = (t - (detail::t0 + detail::dt * static_cast<double>(m))) / detail::dt;
  double sp[6], dsp[6], ddsp[6];
  for (int p = 0; p < 6; ++p) {
    sp[p] = std::pow(s, p);
    dsp[p] = p >= 1 ? p * std::pow(s, p - 1) / detail::dt : 0.0;
    ddsp[p] = p >= 2 ? p * (p - 1) * std::pow(s, p - 2) / (detail::dt * detail::dt) : 0.0;
  }
  const double h = detail::dt, h2 = detail::dt * detail::dt;
  for (std::size_t i = 0; i < n_joints; ++i) {
    const double node[6] = {detail::y[m][i], h * detail::yd[m][i], h2 * detail::ydd[m][i],
                            detail::y[m + 1][i], h * detail::yd[m + 1][i], h2 * detail::ydd[m + 1][i]};
    double p0 = 0.0, p1 = 0.0, p2 = 0.0;
    for (int p = 0; p < 6; ++p) {
      double c = 0.0;
      for (int b = 0; b < 6; ++b) c += detail::quintic[b][p] * node[b];
      p0 += sp[p] * c;
      p1 += dsp[p] * c;
      p2 += ddsp[p] * c;
    }
    q[i] = p0;
    if (qd) qd[i] = p1;
    if (qdd) qdd[i] = p2;
  }
""" + _EVAL_TAIL

