"""The multi-task (group) Lasso path of eq. (1) on its Gram, solved exactly along a λ1 grid.

For fixed features eq. (1) is, up to a constant, the group Lasso on the Gram
``G = ΨᵀΨ + λ2 Ψ̈ᵀΨ̈`` (k × k) and ``b = ΨᵀY`` (k × m):

    f(θ) = tr(θᵀGθ) − 2 tr(θᵀb) + λ Σ_j ‖θ_j‖₂ .

This module follows its solution θ(λ) from λ_max = max_j ‖2 b_j‖ (θ = 0)
down a decreasing grid, and finds the *entry* λ of each row exactly.

Restricted solutions (reduced Newton)
-------------------------------------
On an active set A with row norms n_j = ‖θ_j‖ > 0 the optimality conditions
``2(Gθ − b)_j + λ θ_j / n_j = 0`` say ``θ_A = M(n)⁻¹ b_A`` with
``M(n) = G_AA + diag(λ / (2 n))``: given the |A| norms, θ is one SPD solve.
The norms are the root of the |A| equations ``F(s) = log ‖θ_j(s)‖ − s_j = 0``
in ``s = log n``, solved by Newton with the exact Jacobian
``∂F/∂s = K − I``, ``K_ji = c_i (M⁻¹)_ji (θ_i · θ_j) / n_j²``,
``c = λ / (2n)`` — an |A| × |A| system instead of the |A|·m one of a Newton
step on θ (rows whose norm is too small step in n instead of log n, where
their equation is nearly linear). The tangent of the restricted path in
``x = log λ`` is ``ds/dx = (K − I)⁻¹ K 1``; the cubic Hermite through the last
two points (in the norms, which stay smooth through an entry) predicts the
next one, where one Newton step (relative step ≤ 3e-3, so the error left is
~1e-5) usually suffices. The march solves every 1st … 3rd grid point (as the
last prediction error allows; a grid coarser than 0.15 in log λ is refined)
and fills the points in between by the same Hermite interpolant (~1e-4).

Entries
-------
An inactive row j is optimal at zero while ``φ_j(λ) = ‖g_j‖ − λ ≤ 0``,
``g = 2(Gθ − b)``. When φ_j turns positive between two solved points, the
restricted path is smooth across the interval, so φ_j is interpolated by the
cubic Hermite polynomial through its values and exact derivatives
(``dφ_j/dx = u_j · 2 G_jA dθ_A/dx − λ``) at both ends and its root is the
entry (error ~h⁴, h the log step); a shallow crossing (|dφ/dx| < 0.2 λ, which
amplifies φ's error) is refined by Newton on φ with tight solves. The row
joins A at the first grid point below its entry, its norm from
``n_j (G_jj − γ) = φ_j / 2`` where γ is the old rows' first-order answer to it
(through the reduced system), and the old rows shifted by that answer. When
several rows enter before that grid point the march restarts just below the
first entry. A row whose norm collapses (log norm 40 below the largest)
leaves A; an interval where one leaves while another enters is marched in
sub-steps. Should Newton stall, the point is solved by
:func:`app.core.fit.enet.elastic_net` on the compressed problem (exact, slower).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

__all__ = ["group_lasso_path"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Relative sub-step below an entry where the march restarts (several entries in one interval).
_DELTA = 1e-6
#: A row whose log norm falls this far below the largest one has left the active set.
_DROP = 40.0
#: A Newton step (in log norms) below this is the last one: the error left is ~its square.
_ACCEPT = 3e-3
#: Inactive rows with φ_j > _VIOLATION · λ have entered.
_VIOLATION = 1e-7
_MAX_NEWTON = 40
#: Grid points per solved step at most, and the first Newton step the stride aims at.
_MAX_STRIDE = 3
_TARGET_STEP = 2.5e-3
#: An entry whose |dφ/dx| is below this (× λ) is refined by tight solves (φ's error is amplified).
_SHALLOW = 0.2
#: The march's grid spacing in log λ at most (a coarser grid is refined).
_MAX_H = 0.15


class _Stall(RuntimeError):
    """Newton did not converge on a restricted problem."""


class _Point:
    """A restricted solution at λ = e^x: active rows A (sorted), their log norms and derivatives."""

    __slots__ = ("x", "lam", "A", "I", "s", "ds", "Th", "Minv", "c", "gI", "gn2", "GIA", "violated", "_phi", "u0", "lu", "piv", "n", "dn")

    @property
    def phi(self) -> FloatArray:
        """φ_j = ‖g_j‖ − λ of the inactive rows (positive: the row has entered)."""
        if self._phi is None:
            self._phi = np.sqrt(self.gn2) - self.lam
        return self._phi



class _Restricted:
    """The group Lasso on (G, b) restricted to an active set, solved at any λ."""

    def __init__(self, G: FloatArray, b: FloatArray) -> None:
        self.G, self.b = G, b
        self.k, self.m = b.shape
        self._key: bytes | None = None
        self.A: IntArray | None = None
        self._eye = np.eye(self.k)
        self.n_newton = 0

    def _use(self, A: IntArray) -> None:
        key = A.tobytes()
        if key == self._key:
            self.A = A
            return
        self._key = key
        G, b = self.G, self.b
        a, m = A.size, self.m
        inactive = np.ones(self.k, bool)
        inactive[A] = False
        I = inactive.nonzero()[0]
        GA = G[A]
        self.A, self.I = A, I
        self.GA = GA[:, A]
        self.GIA = G[I][:, A]
        self.GIA2, self.bI2 = 2.0 * self.GIA, 2.0 * b[I]
        self.eye = self._eye[:a, :a]
        rhs = np.empty((a, m + a), order="F")
        rhs[:, :m] = b[A]
        rhs[:, m:] = self.eye
        self.rhs = rhs
        self.buf = np.empty((a, 2), order="F")

    def solve(self, A: IntArray, x: float, s: FloatArray, accept: float = _ACCEPT) -> _Point:
        """Restricted optimum at λ = e^x on A, Newton from the log norms s.

        Rows that collapse leave A (the returned point's A may be smaller).
        Raises :class:`_Stall` when Newton does not converge.
        """
        m = self.m
        lam = math.exp(x)
        lhalf = x + math.log(0.5)
        if A is not self.A:
            self._use(A)
        u0 = -1.0
        for _ in range(_MAX_NEWTON):
            self.n_newton += 1
            c = np.exp(lhalf - s)                # λ / (2 n)
            M = self.GA.copy()
            M.flat[::M.shape[0] + 1] += c
            # M is symmetric: its transpose is the Fortran-ordered array LAPACK wants
            _, X, info = lapack.dposv(M.T, self.rhs, overwrite_a=1)
            if info != 0:
                raise _Stall(f"restricted matrix not positive definite (info {info})")
            Th = X[:, :m]
            Minv = X[:, m:]
            W = Th @ Th.T
            nn2 = W.diagonal().copy()
            K = Minv * W
            K *= c
            K /= nn2[:, None]
            F = 0.5 * np.log(nn2) - s
            # Newton in mixed coordinates: rows whose norm is too small (F > 0)
            # step in n (their equation is nearly linear in n: one step from
            # any positive start), the others in log n (nearly linear there)
            buf = self.buf
            mixed = abs(F).max() > 0.05
            if mixed:
                up = F > 0.0
                buf[:, 0] = np.minimum(F, 0.0) - np.expm1(-np.maximum(F, 0.0))
            else:
                buf[:, 0] = F
            buf[:, 1] = K.sum(axis=1)
            K -= self.eye
            lu, piv, sol, info = lapack.dgesv(K, buf, overwrite_a=1)
            if info != 0:
                raise _Stall(f"singular Newton system (info {info})")
            u = -sol[:, 0]
            if mixed and up.any():
                u = np.where(up, np.log1p(np.maximum(u, -0.99)), u)
            umax = abs(u).max()
            if u0 < 0.0:
                u0 = umax
            if umax <= accept:
                Th = Th + Minv @ ((c * u)[:, None] * Th)
                s = s + u
                break
            s = s + np.minimum(u, 10.0)
            low = s < s.max() - _DROP
            if low.any():
                keep = ~low
                A, s = A[keep], s[keep]
                self._use(A)
        else:
            raise _Stall("Newton did not converge")
        p = _Point()
        p.x, p.lam, p.A, p.I, p.s, p.ds, p.c = x, lam, A, self.I, s, sol[:, 1], c
        p.n = np.exp(s)
        p.dn = p.n * p.ds
        p.Th, p.Minv, p.lu, p.piv = Th, Minv, lu, piv
        gI = self.GIA2 @ Th - self.bI2
        p.gI, p.GIA, p._phi, p.u0 = gI, self.GIA, None, float(u0)
        p.gn2 = (gI * gI).sum(axis=1)
        p.violated = bool(gI.size) and float(p.gn2.max()) > (lam * (1.0 + _VIOLATION)) ** 2
        return p

    def dphi(self, p: _Point, v: IntArray) -> FloatArray:
        """dφ/dx of the inactive rows at positions v of ``p.I``, along p's restricted path."""
        dc = p.c * (1.0 - p.ds)
        dth = -(p.Minv @ (dc[:, None] * p.Th))
        dg = 2.0 * (p.GIA[v] @ dth)
        gv = p.gI[v]
        return np.einsum("ij,ij->i", gv, dg) / np.sqrt(np.einsum("ij,ij->i", gv, gv)) - p.lam


def _hermite(t, h: float, p0, d0, p1, d1):
    """Cubic Hermite on [0, 1] (values p, x-derivatives d, h = x1 − x0) at t; broadcasts."""
    t2 = t * t
    t3 = t2 * t
    return (2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + t) * h * d0 + (3 * t2 - 2 * t3) * p1 + (t3 - t2) * h * d1


def _cubic(t: float, h: float, p0: float, d0: float, p1: float, d1: float) -> tuple[float, float]:
    """:func:`_hermite` and its d/dt at a scalar t."""
    t2 = t * t
    v = _hermite(t, h, p0, d0, p1, d1)
    dv = (6 * t2 - 6 * t) * (p0 - p1) + (3 * t2 - 4 * t + 1) * h * d0 + (3 * t2 - 2 * t) * h * d1
    return v, dv


def _root(h: float, p0: float, d0: float, p1: float, d1: float) -> float:
    """t in [0, 1] where the cubic Hermite (p0 ≤ 0 < p1) crosses zero (safeguarded Newton)."""
    if p0 >= 0.0:
        return 0.0
    lo, hi = 0.0, 1.0
    t = p0 / (p0 - p1)
    for _ in range(60):
        v, dv = _cubic(t, h, p0, d0, p1, d1)
        if v > 0.0:
            hi = t
        else:
            lo = t
        tn = t - v / dv if dv != 0.0 else 0.5 * (lo + hi)
        if not lo < tn < hi:
            tn = 0.5 * (lo + hi)
        if abs(tn - t) <= 1e-14:
            return tn
        t = tn
    return t


def _interp_s(S: _Point, T: _Point, x: float) -> FloatArray:
    """Log norms at x between two points of one restricted path (Hermite in the norms)."""
    h = T.x - S.x
    n = _hermite((x - S.x) / h, h, S.n, S.dn, T.n, T.dn)
    return np.log(np.maximum(n, 1e-300 + 1e-12 * np.minimum(S.n, T.n)))


def _predict(S: _Point, prev: _Point | None, x: float) -> FloatArray:
    """Log norms at x from S, extrapolated in the norms (smooth through an entry, where log n is not).

    Third order (the cubic Hermite through the previous point of the same
    restricted path and S), else linear in λ (exact for a row just entered).
    """
    dx = x - S.x
    n = S.n
    if prev is not None:
        # the cubic Hermite through prev and S (values and tangents), extrapolated
        h = S.x - prev.x
        pred = _hermite((x - prev.x) / h, h, prev.n, prev.dn, n, S.dn)
    else:
        pred = n + math.expm1(dx) * S.dn
    if pred.min() > 1e-3 * n.max():
        return np.log(pred)
    return np.where(pred > 1e-3 * n, np.log(np.maximum(pred, 1e-300)), S.s + dx * S.ds)


class _Path:
    """The march along the grid; records each row's first entry λ."""

    def __init__(self, G: FloatArray, b: FloatArray) -> None:
        self.P = _Restricted(G, b)
        self.entry = np.zeros(self.P.k)
        self._compressed: tuple[FloatArray, FloatArray] | None = None

    def _enter(self, j: int, lam: float) -> None:
        if self.entry[j] == 0.0:
            self.entry[j] = lam

    def _add(self, T: _Point, v: int, x: float, s_old: FloatArray, phi_j: float) -> _Point:
        """Solve at x with inactive row I[v] of T added, started from the first-order response.

        The new row θ_j = n_j u_j (u_j = −g_j/‖g_j‖) shifts b_A by −G_Aj θ_j; the old
        rows answer through the reduced system (``δs = −J⁻¹ ∂F/∂b δb``) and θ_j's
        own condition ``n_j (G_jj − γ) = φ_j / 2`` takes that answer (γ) into account.
        """
        j = int(T.I[v])
        gcj = T.GIA[v]
        gv = T.gI[v]
        u = -gv / math.sqrt(float(gv @ gv))
        w = T.Minv @ gcj
        Thu = T.Th @ u
        f = w * Thu * np.exp(-2.0 * T.s)
        ds = -lapack.dgetrs(T.lu, T.piv, f)[0]
        dth_u = w + T.Minv @ (T.c * ds * Thu)      # (response to δb = G_Aj ⊗ u) · u
        Gjj = self.P.G[j, j]
        stiff = Gjj - float(gcj @ dth_u)
        n_j = max(phi_j, 1e-300) / (2.0 * max(stiff, 1e-12 * Gjj, 1e-300))
        pos = int(np.searchsorted(T.A, j))
        A2 = np.concatenate((T.A[:pos], [j], T.A[pos:]))
        s1 = s_old - n_j * ds
        s2 = np.concatenate((s1[:pos], [math.log(n_j)], s1[pos:]))
        return self.P.solve(A2, x, s2)

    def _refine(self, S: _Point, T: _Point, v: int, x: float, hi: float, lo: float) -> float:
        """Root of φ_v on the restricted path through S and T, from x (Newton, tight solves)."""
        P = self.P
        for _ in range(6):
            Q = P.solve(S.A, x, _interp_s(S, T, x), accept=1e-9)
            if Q.A.size != S.A.size:
                break
            phi = float(Q.phi[v])
            if phi > 0.0:
                lo = x
            else:
                hi = x
            d = float(P.dphi(Q, np.array([v]))[0])
            xn = x - phi / d if d != 0.0 else 0.5 * (lo + hi)
            if abs(xn - x) <= 1e-10:
                return xn
            x = xn if lo <= xn <= hi else 0.5 * (lo + hi)
        return x

    def exact(self, x: float) -> _Point:
        """The point at λ = e^x from the exact solver (fallback when Newton stalls)."""
        from app.core.fit.enet import compress_gram, elastic_net

        if self._compressed is None:
            self._compressed = compress_gram(self.P.G, self.P.b)
        Xc, Yc = self._compressed
        lam = math.exp(x)
        res = elastic_net(Xc, np.zeros_like(Xc), Yc, lam, 0.0)
        A = np.flatnonzero(res.active)
        for j in A:
            self._enter(int(j), lam)
        s = np.log(np.linalg.norm(res.theta[A], axis=1))
        return self.P.solve(A, x, s)

    def advance(self, S: _Point, prev: _Point | None, xs: FloatArray, lt: int, depth: int = 0,
                single: bool = True) -> tuple[_Point, _Point | None, int, list[tuple[_Point, _Point, float]]] | None:
        """March from S towards grid point lt, recording entries.

        Stops at the first grid point after an entry. Returns ``(T, prev, l,
        pieces)``: the point at grid point l ≤ lt, the point it was predicted
        from when both lie on one smooth restricted path (else None), and the
        smooth pieces ``(P0, P1, x_lo)`` crossed: on [x_lo, P0.x] the path is
        the restricted path through P0 and P1 (same rows). A row that leaves
        on the way is accepted when ``single`` (no grid point in between) and
        nothing enters; else, or when Newton stalls, None (march in smaller steps).
        """
        P = self.P
        xb = float(xs[lt])
        if depth > 2 * self.P.k + 4:
            return None      # entries and exits that the violation test and Newton disagree on
        try:
            T = P.solve(S.A, xb, _predict(S, prev, xb))
        except _Stall:
            return None
        if T.A.size != S.A.size:
            return (T, None, lt, []) if single and not T.violated else None
        if not T.violated:
            return T, S, lt, [(S, T, T.x)]
        V = np.flatnonzero(T.phi > _VIOLATION * T.lam)
        if S.x - xb <= 4.0 * _DELTA:
            # entries within a sub-step of xb: the strongest violator enters at xb
            v = int(V[np.argmax(T.phi[V])])
            self._enter(int(T.I[v]), T.lam)
            try:
                T2 = self._add(T, v, xb, T.s, float(T.phi[v]))
            except _Stall:
                return None
            # the grid points above xb lie on S's restricted path, which T (on S's rows) closes
            if not T2.violated:
                return T2, None, lt, [(S, T, xb)]
            out = self.advance(T2, None, xs, lt, depth + 1, single)
            return None if out is None else (out[0], out[1], out[2], [(S, T, xb)])
        d0, d1 = P.dphi(S, V), P.dphi(T, V)
        h = T.x - S.x
        roots = [_root(h, float(S.phi[v]), float(d0[i]), float(T.phi[v]), float(d1[i]))
                 for i, v in enumerate(V)]
        i = int(np.argmin(roots))   # the first along the path (largest λ)
        v, t = int(V[i]), roots[i]
        p0, dp0, p1, dp1 = float(S.phi[v]), float(d0[i]), float(T.phi[v]), float(d1[i])
        xe = S.x + t * h
        _, dv = _cubic(t, h, p0, dp0, p1, dp1)
        if abs(dv / h) < _SHALLOW * T.lam:
            # a shallow crossing amplifies the error of φ: Newton on φ(x) with tight solves
            try:
                xe = self._refine(S, T, v, xe, S.x, T.x)
            except _Stall:
                pass
            t = (xe - S.x) / h
        self._enter(int(T.I[v]), math.exp(xe))
        pieces = [(S, T, xe)]
        # the first grid point below the entry
        le = lt
        while le > 0 and xs[le - 1] < xe:
            le -= 1
        try:
            if le < lt:
                xl = float(xs[le])
                phi_l, _ = _cubic((xl - S.x) / h, h, p0, dp0, p1, dp1)
                T2 = self._add(T, v, xl, _interp_s(S, T, xl), max(phi_l, 1e-12 * T.lam))
            else:
                T2 = self._add(T, v, xb, T.s, p1)
            if not T2.violated:
                return T2, None, le, pieces
            # several entries before that grid point: restart just below the first one
            xe2 = xe + math.log1p(-_DELTA)
            if xe2 <= float(xs[le]) + 4.0 * _DELTA:
                out = self.advance(T2, None, xs, le, depth + 1, single)
            else:
                _, dv = _cubic(t, h, p0, dp0, p1, dp1)
                S2 = self._add(T, v, xe2, _interp_s(S, T, xe2), max(dv / h * (xe2 - xe), 1e-12 * T.lam))
                out = self.advance(S2, None, xs, le, depth + 1, True)
        except _Stall:
            return None
        if out is None:
            return None
        return out[0], out[1], out[2], pieces + out[3]


    def submarch(self, S: _Point, xb: float, depth: int = 1) -> _Point:
        """The point at xb from S through four sub-steps (where a row leaves while others enter)."""
        sub = np.linspace(S.x, xb, 5)
        prev: _Point | None = None
        for l in range(4):
            out = self.advance(S, prev, sub, l + 1)
            if out is not None:
                S, prev = out[0], out[1]
            elif depth < 6:
                S, prev = self.submarch(S, float(sub[l + 1]), depth + 1), None
            else:
                S, prev = self.exact(float(sub[l + 1])), None
        return S


def _fill(norms: FloatArray, xs: FloatArray, lo: int, hi: int, pieces: list[tuple[_Point, _Point, float]]) -> None:
    """Norms at the grid points lo … hi−1 from the smooth pieces (Hermite in the norms)."""
    l = lo
    for P0, P1, x_lo in pieces:
        e = l
        while e < hi and xs[e] >= x_lo:
            e += 1
        if e > l:
            h = P1.x - P0.x
            n = _hermite(((xs[l:e] - P0.x) / h)[:, None], h, P0.n, P0.dn, P1.n, P1.dn)
            norms[P0.A, l:e] = np.maximum(n, 0.0).T
            l = e
    # grid points in the sub-steps below an entry (if any) take the next piece's start
    if l < hi:
        P0 = pieces[-1][1]
        norms[P0.A, l:hi] = P0.n[:, None]


def group_lasso_path(G: FloatArray, b: FloatArray, lam: FloatArray) -> tuple[FloatArray, FloatArray, int]:
    """Row norms along the path and each row's entry λ, exactly (to ~1e-5 relative).

    The path is solved at every ``stride``-th grid point (1 … 3, chosen from
    how well the previous step was predicted) and at each entry; the norms at
    the grid points in between are the cubic Hermite interpolant of the smooth
    restricted path through its neighbours (values and exact tangents).

    Parameters
    ----------
    G : ndarray, shape (k, k)
        ``ΨᵀΨ + λ2 Ψ̈ᵀΨ̈`` (positive semi-definite).
    b : ndarray, shape (k, m)
        ``ΨᵀY``.
    lam : ndarray, shape (L,)
        Decreasing λ grid (eq. (1) scale) with ``lam[0] = max_j ‖2 b_j‖ > 0``.

    Returns
    -------
    norms : ndarray, shape (k, L)
        ‖θ_j(λ_l)‖₂ of the optimum of eq. (1) at each grid point.
    entry : ndarray, shape (k,)
        The largest λ ≥ ``lam[-1]`` at which row j becomes non-zero (0 if it
        never does on the grid).
    n_newton : int
        Newton iterations used (for diagnostics).
    """
    k, _ = b.shape
    x_grid = np.log(lam)
    # march on a grid no coarser than _MAX_H in log λ (Hermite is exact to ~h⁴)
    split = np.maximum(np.ceil((x_grid[:-1] - x_grid[1:]) / _MAX_H).astype(int), 1)
    keep = np.concatenate([[0], np.cumsum(split)])
    if split.size and split.max() > 1:
        seg = np.repeat(np.arange(split.size), split)
        frac = (np.arange(seg.size) - keep[seg]) / split[seg]
        xs = np.append(x_grid[seg] + frac * (x_grid[seg + 1] - x_grid[seg]), x_grid[-1])
    else:
        xs = x_grid
    L = xs.size
    path = _Path(G, b)
    norms = np.zeros((k, L))
    b2 = 2.0 * np.sqrt(np.einsum("ij,ij->i", b, b))
    lam_max = float(b2.max())
    A = np.flatnonzero(b2 >= lam_max * (1.0 - 1e-12))
    path.entry[A] = lam_max
    x0 = math.log(lam_max) + math.log1p(-_DELTA)
    n0 = np.maximum(b2[A] - math.exp(x0), 1e-300) / (2.0 * np.maximum(np.diag(G)[A], 1e-300))
    try:
        S = path.P.solve(A, x0, np.log(n0))
    except _Stall:
        S = path.exact(x0)
    prev: _Point | None = None
    l, stride = 0, 1
    while l < L - 1:
        lt = min(l + stride, L - 1)
        out = path.advance(S, prev, xs, lt, single=lt == l + 1)
        if out is None and lt > l + 1:
            stride = 1
            continue
        if out is None:
            T, prev, le = path.submarch(S, float(xs[lt])), None, lt
        else:
            T, prev, le, pieces = out
            if le > l + 1:
                _fill(norms, xs, l + 1, le, pieces)
        norms[T.A, le] = T.n
        if prev is None:
            stride = 1
        else:
            # the first Newton step measures the prediction error (∝ stride⁴)
            stride = int(min(_MAX_STRIDE, max(1, stride * (_TARGET_STEP / max(T.u0, 1e-12)) ** 0.25)))
        S, l = T, le
    return norms[:, keep], path.entry, path.P.n_newton
