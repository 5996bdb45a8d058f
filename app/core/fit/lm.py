"""Levenberg–Marquardt step on the features and coefficients of eq. (1).

For fixed support (the non-zero rows of θ), eq. (1)

    f(β, θ) = ‖Y − Ψ_c(β)θ‖²_F + λ2 ‖Ψ̈(β)θ‖²_F + λ1 Σ_l ‖θ_l‖₂

is a sum of squares plus a group norm that is smooth away from zero. It is
minimised jointly over β = (μ, log σ²) per block and feature and θ by
Levenberg–Marquardt with the Gauss–Newton matrix of the squared terms plus
the exact Hessian of the group norm. The matrix has structure: the β-block
is block-diagonal over the B blocks (cLSDP: joints), so θ is kept and β is
eliminated per block (a Schur complement), which costs B small solves of
size 2k and one of size k·m per iteration, instead of one dense solve of
size 2Bk + km.

With the data in normalised units (time in [0, 1], ‖Y‖_F = 1, see
:mod:`app.core.fit.scaling`) every tolerance here is relative, so the step is
invariant to the units of q and t. Gaussians and their derivatives are
formed from ``w = d/σ²`` and ``ψ = exp(−d w / 2) ≤ 1`` with σ² bounded below,
so nothing overflows.

This is what makes a fit take tens of iterations instead of hundreds of
quasi-Newton evaluations (METHOD-NOTES #2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve

from app.core.fit.enet import group_newton_solve

__all__ = ["LMResult", "lm_minimise", "OFF_CENTRE", "is_off"]

FloatArray = NDArray[np.float64]

#: Normalised centre of a feature that is switched off for one block (cLSDP:
#: a feature private to other joints); ψ is exactly 0 on the data there.
OFF_CENTRE = -1.0e3


def is_off(C: FloatArray) -> NDArray[np.bool_]:
    """Which (block, feature) pairs are switched off (centre far before the data)."""
    return C < 0.5 * OFF_CENTRE


@dataclass
class LMResult:
    """Outcome of :func:`lm_minimise`.

    Attributes
    ----------
    C, S : ndarray, shape (B, k)
        Centres and widths σ² (normalised units).
    theta : ndarray, shape (k, m)
    cost : float
        Eq. (1) at the result (normalised units).
    n_iter, n_eval : int
        LM iterations and cost evaluations.
    reason : str
        "converged", "max_iter", "no descent" or "non-finite".
    """

    C: FloatArray
    S: FloatArray
    theta: FloatArray
    cost: float
    n_iter: int
    n_eval: int
    reason: str


def _kron_eye(A: FloatArray, m: int) -> FloatArray:
    """``np.kron(A, I_m)`` for a square A (k, k), as one broadcast product (km, km)."""
    k = A.shape[0]
    out = np.zeros((k, m, k, m))
    i = np.arange(m)
    out[:, i, :, i] = A
    return out.reshape(k * m, k * m)


def _basis(u: FloatArray, C: FloatArray, S: FloatArray, center: bool, jac: bool):
    """Ψ (centred if ``center``) and Ψ̈, (B, N, k); with ``jac`` also their first and second
    derivatives w.r.t. (μ, ℓ = log σ²).

    With ``a = t − μ``, ``w = a/σ²``, ``z = a w = a²/σ²``, ``ψ = exp(−z/2)`` ≤ 1:
    ψ_μ = wψ, ψ_ℓ = ½zψ, ψ_μμ = (z − 1)ψ/σ², ψ_μℓ = w(½z − 1)ψ, ψ_ℓℓ = (¼z² − ½z)ψ;
    ψ̈ = (z − 1)ψ/σ², ψ̈_μ = w(z − 3)ψ/σ², ψ̈_ℓ = (½z² − 5/2 z + 1)ψ/σ²,
    ψ̈_μμ = (z² − 6z + 3)ψ/σ⁴, ψ̈_μℓ = w(½z² − 9/2 z + 6)ψ/σ², ψ̈_ℓℓ = (¼z³ − 11/4 z² + 11/2 z − 1)ψ/σ².
    Every factor is a polynomial in z times ψ, which decays faster than any
    polynomial grows, and σ² is bounded below, so nothing overflows.

    Returns ``(psic, pdd)`` or ``(psic, pdd, U, V, H0, H2)`` with U = [ψ_μ, ψ_ℓ]
    (centred like Ψ), V = [ψ̈_μ, ψ̈_ℓ] (B, N, 2k) and H0 = [ψ_μμ, ψ_μℓ, ψ_ℓℓ],
    H2 = [ψ̈_μμ, ψ̈_μℓ, ψ̈_ℓℓ] (3, B, N, k) (uncentred: they only meet centred residuals).
    """
    psic, pdd, parts = _basis_parts(u, C, S, center)
    if not jac:
        return psic, pdd
    return _basis_jac(psic, pdd, parts, center)


def _basis_parts(u: FloatArray, C: FloatArray, S: FloatArray, center: bool):
    """Ψ (centred if ``center``), Ψ̈ (B, N, k) and the intermediates (1/σ², w, z, ψ, ψ/σ²)
    that :func:`_basis_jac` turns into the derivatives, so an accepted trial point
    does not evaluate its Gaussians twice."""
    a = u[None, :, None] - C[:, None, :]            # (B, N, k)
    inv = 1.0 / S[:, None, :]
    w = a * inv
    z = a * w
    psi = np.exp(-0.5 * z)
    pi = psi * inv
    pdd = (z - 1.0) * pi
    psic = psi - psi.sum(axis=1, keepdims=True) / psi.shape[1] if center else psi
    return psic, pdd, (inv, w, z, psi, pi)


def _basis_jac(psic: FloatArray, pdd: FloatArray, parts: tuple, center: bool):
    """``_basis(..., jac=True)`` from :func:`_basis_parts`' output (same arrays, same order)."""
    inv, w, z, psi, pi = parts
    z2 = z * z
    Dm = w * psi
    Dl = 0.5 * z * psi
    Em = w * (z - 3.0) * pi
    El = (0.5 * z2 - 2.5 * z + 1.0) * pi
    H0 = np.stack([(z - 1.0) * pi, w * (0.5 * z - 1.0) * psi, (0.25 * z2 - 0.5 * z) * psi])
    H2 = np.stack([(z2 - 6.0 * z + 3.0) * pi * inv, w * (0.5 * z2 - 4.5 * z + 6.0) * pi,
                   (0.25 * z2 * z - 2.75 * z2 + 5.5 * z - 1.0) * pi])
    D = np.concatenate([Dm, Dl], axis=2)
    if center:
        D -= D.sum(axis=1, keepdims=True) / D.shape[1]
    return psic, pdd, D, np.concatenate([Em, El], axis=2), H0, H2


def _cost(Yb: FloatArray, psic: FloatArray, pdd: FloatArray, theta: FloatArray,
          lambda1: float, lambda2: float) -> tuple[float, FloatArray, FloatArray]:
    R = Yb - psic @ theta
    A = pdd @ theta
    f = float(np.sum(R * R) + lambda2 * np.sum(A * A)
              + lambda1 * np.sum(np.linalg.norm(theta, axis=1)))
    return f, R, A


def lm_minimise(u: FloatArray, Yb: FloatArray, C: FloatArray, S: FloatArray, theta: FloatArray,
                lambda1: float, lambda2: float, *, center: bool, logS_bounds: tuple[float, float],
                max_iter: int = 100, ftol: float = 1e-9) -> LMResult:
    """Minimise eq. (1) over (μ, log σ²) with θ = θ*(μ, σ²) (variable projection).

    θ*(β) is the exact minimiser of eq. (1) over the non-zero rows for the
    features β (a few Newton steps from the previous θ*). The reduced cost
    f(β) = f(β, θ*(β)) has gradient ∂f/∂β at θ* (envelope theorem) and
    Hessian H_ββ − H_βθ H_θθ⁻¹ H_θβ (the Schur complement of the full
    Hessian), on which Levenberg–Marquardt steps. Rows whose optimum becomes
    zero leave on the way (the support only shrinks here; the Elastic Net
    after the step can bring features back).

    Parameters
    ----------
    u : ndarray, shape (N,)
        Normalised sample times.
    Yb : ndarray, shape (B, N, m)
        Centred, normalised data per block.
    C, S : ndarray, shape (B, k)
        Start centres and widths σ² (normalised); off pairs (:func:`is_off`)
        stay off.
    theta : ndarray, shape (k, m)
        Start coefficients (every row non-zero).
    lambda1, lambda2 : float
        Penalties in normalised units.
    center : bool
        Ψ's columns centred (fitted intercept).
    logS_bounds : (float, float)
        Bounds on log σ² (normalised).
    max_iter : int
        Iteration cap.
    ftol : float
        Stop when the model predicts, or a step achieves, a decrease below
        ``ftol`` × f.

    Returns
    -------
    LMResult
    """
    B, k = C.shape
    m = theta.shape[1]
    off = is_off(C)
    lo, hi = logS_bounds
    C = C.copy()
    L = np.clip(np.log(S), lo, hi)
    eye_m = np.eye(m)
    mu, nu = 1e-2, 2.0
    reason = "max_iter"
    psic, pdd = _basis(u, C, np.exp(L), center, jac=False)
    theta, keep = theta_star(psic, pdd, Yb, theta, lambda1, lambda2)
    C, L, off, theta = C[:, keep], L[:, keep], off[:, keep], theta
    n_eval = 1
    basis = _basis(u, C, np.exp(L), center, jac=True)
    f, R, A = _cost(Yb, basis[0], basis[1], theta, lambda1, lambda2)
    if not np.isfinite(f) or theta.shape[0] == 0:
        return LMResult(C, np.exp(L), theta, f, 0, n_eval, "non-finite" if not np.isfinite(f) else "converged")
    sysm = _system(basis, R, A, theta, off, lambda1, lambda2, eye_m)
    it = 0
    for it in range(1, max_iter + 1):
        k = theta.shape[0]
        # a log σ² at its bound whose descent direction points outward is held there
        gB = sysm[0]
        Lb = np.concatenate([np.zeros_like(L), L], axis=1)
        isL = np.concatenate([np.zeros_like(off), np.ones_like(off)], axis=1)
        held = isL & (((Lb <= lo + 1e-12) & (gB > 0)) | ((Lb >= hi - 1e-12) & (gB < 0)))
        step = None
        for exact in (True, False):  # exact Hessian where positive definite, else Gauss–Newton
            step = _step(sysm, mu, held, exact)
            if step is not None:
                break
        if step is None:
            mu, nu = mu * nu, nu * 2.0
            if mu > 1e12:
                reason = "no descent"
                break
            continue
        dbeta, _, pred = step
        if not np.isfinite(pred) or pred < 0:
            mu, nu = mu * nu, nu * 2.0
            if mu > 1e12:
                reason = "no descent"
                break
            continue
        if pred <= ftol * max(f, 1e-300):
            reason = "converged"
            break
        db = dbeta
        Cn = np.where(off, C, C + db[:, :k])
        Ln = np.minimum(np.maximum(L + db[:, k:], lo), hi)
        psic_n, pdd_n, parts_n = _basis_parts(u, Cn, np.exp(Ln), center)
        thn, keep = theta_star(psic_n, pdd_n, Yb, theta, lambda1, lambda2)
        if not keep.all():
            psic_n, pdd_n = psic_n[:, :, keep], pdd_n[:, :, keep]
            parts_n = tuple(p[:, :, keep] for p in parts_n)
        fn, Rn, An = _cost(Yb, psic_n, pdd_n, thn, lambda1, lambda2)
        n_eval += 1
        rho = (f - fn) / pred if np.isfinite(fn) else -1.0
        if rho <= 0:
            mu, nu = mu * nu, nu * 2.0
            if mu > 1e12:
                reason = "no descent"
                break
            continue
        small = (f - fn) <= ftol * f
        C, L, off, theta = Cn[:, keep], Ln[:, keep], off[:, keep], thn
        mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        nu = 2.0
        if theta.shape[0] == 0:
            f = fn
            reason = "converged"
            break
        basis = _basis_jac(psic_n, pdd_n, parts_n, center)
        f, R, A = fn, Rn, An
        sysm = _system(basis, R, A, theta, off, lambda1, lambda2, eye_m)
        if small and keep.all():
            reason = "converged"
            break
    return LMResult(C, np.exp(L), theta, f, it, n_eval, reason)


def theta_star(psic: FloatArray, pdd: FloatArray, Yb: FloatArray, theta: FloatArray,
               lambda1: float, lambda2: float, max_steps: int = 20
               ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Minimiser of eq. (1) over θ for fixed features, from a near-optimal ``theta``.

    Rows whose optimum (the others fixed) is zero are dropped first; the
    rest get damped Newton steps (the problem is convex and smooth on
    non-zero rows), each solved in Woodbury form (:func:`group_newton_solve`).
    Returns ``(θ* of the kept rows, keep (k,))``.
    """
    k, m = theta.shape
    X = psic.reshape(-1, k)
    Xdd = pdd.reshape(-1, k)
    Y2 = Yb.reshape(-1, m)
    G = X.T @ X + lambda2 * (Xdd.T @ Xdd)
    b = X.T @ Y2
    keep = np.ones(k, bool)
    th = theta.copy()
    if lambda1 > 0:
        g0 = 2.0 * (G @ th - b) - 2.0 * np.diag(G)[:, None] * th   # smooth gradient with θ_l = 0
        keep = np.linalg.norm(g0, axis=1) > lambda1
        if not keep.all():
            G, b, th = G[np.ix_(keep, keep)], b[keep], th[keep]
    kk = th.shape[0]
    if kk == 0:
        return th, keep
    if lambda1 == 0:
        try:
            return np.linalg.solve(G, b), keep
        except np.linalg.LinAlgError:
            return np.linalg.lstsq(G, b, rcond=None)[0], keep
    G2 = 2.0 * G
    gscale = max(float(np.max(np.abs(b))), lambda1)

    def fval(T: FloatArray) -> float:
        return float(np.einsum("ij,ij->", T, G @ T - 2.0 * b)
                     + lambda1 * np.sqrt(np.einsum("ij,ij->i", T, T)).sum())

    f0 = fval(th)
    for _ in range(max_steps):
        nrm = np.sqrt(np.einsum("ij,ij->i", th, th))
        if np.any(nrm <= 0):
            break
        ut = th / nrm[:, None]
        g = 2.0 * (G @ th - b) + lambda1 * ut
        if float(np.max(np.abs(g))) <= 1e-9 * gscale:
            break
        try:
            d = group_newton_solve(G2, lambda1 / nrm, ut, g, structured=True)
        except np.linalg.LinAlgError:
            break
        a = 1.0
        slack = 1e-13 * max(abs(f0), 1e-300)   # a full step that only rounds upwards is converged
        while True:
            trial = th - a * d
            f1 = fval(trial)
            if f1 <= f0 + slack or a < 1e-4:
                break
            a *= 0.25
        if f1 > f0 + slack:
            break
        done = f0 - f1 <= 1e-13 * max(abs(f0), 1e-300)
        th, f0 = trial, f1
        if done:
            break
    return th, keep


def _step(sysm: tuple, mu: float, held: NDArray[np.bool_], exact: bool
          ) -> tuple[FloatArray, FloatArray, float] | None:
    """Damped Newton step of the reduced cost f(β, θ*(β)) and its predicted decrease.

    At θ = θ* (g_θ = 0) the β-part of the Newton step of the full system
    [[H_ββ + μD, H_βθ], [H_θβ, H_θθ]] is the Newton step of the reduced cost,
    whose Hessian is the Schur complement H_ββ − H_βθ H_θθ⁻¹ H_θβ. It is
    solved here with β eliminated per block (B Cholesky factorisations of
    size 2k, one of size km) instead of forming that dense 2Bk × 2Bk matrix.
    ``held`` (B, 2k) variables (log σ² at a bound) do not move. Returns
    ``(δβ (B, 2k), δθ (km,), predicted decrease of the joint step)``, or None
    when the damped matrix is not positive definite.
    """
    gB, gT, Hbb, K, Htt, dB, dT, off2, Hbb_gn, K_gn = sysm
    if not exact:
        Hbb, K = Hbb_gn, K_gn
    fix = off2 | held
    B, k2 = gB.shape
    bi = np.arange(k2)
    Hb = np.where(fix[:, :, None] | fix[:, None, :], 0.0, Hbb)
    Hb[:, bi, bi] = np.where(fix, 1.0, Hb[:, bi, bi] + mu * dB)
    Kf = np.where(fix[:, :, None], 0.0, K)
    g = np.where(fix, 0.0, gB)
    try:
        rhs = np.concatenate([g[:, :, None], Kf], axis=2)
        # per block, one factorisation serves the check and the solve (B small solves)
        sol = np.stack([cho_solve(cho_factor(Hb[b], check_finite=False), rhs[b], check_finite=False)
                        for b in range(B)])
        HiG, HiK = sol[:, :, 0], sol[:, :, 1:]
        Kf2 = Kf.reshape(-1, Kf.shape[2])                     # (B·2k, km)
        Sch = Htt - Kf2.T @ HiK.reshape(-1, HiK.shape[2])
        dth = cho_solve(cho_factor(Sch, check_finite=False), -gT + Kf2.T @ HiG.ravel(),
                        check_finite=False)   # one factorisation; raises if not positive definite
    except np.linalg.LinAlgError:
        return None
    dbeta = -HiG - HiK @ dth
    dbeta[fix] = 0.0
    # the quadratic model of the (undamped) full system along (δβ, δθ)
    Hs = np.where(fix[:, :, None] | fix[:, None, :], 0.0, Hbb)
    quad = (float(np.einsum("ba,bac,bc->", dbeta, Hs, dbeta))
            + 2.0 * float(np.einsum("ba,bai,i->", dbeta, Kf, dth)) + float(dth @ Htt @ dth))
    pred = -(float(np.sum(g * dbeta)) + float(gT @ dth) + 0.5 * quad)
    return dbeta, dth, pred


def _system(basis: tuple, R: FloatArray, A: FloatArray, theta: FloatArray, off: NDArray[np.bool_],
            lambda1: float, lambda2: float, eye_m: FloatArray) -> tuple:
    """Gradient and Hessian blocks of eq. (1) at the current point.

    Gauss–Newton part of the squared terms, plus their exact second-order
    terms (each feature's β only meets its own θ row, so these are 2 × 2
    per feature in the β-block and 2 × m per feature in the β-θ block), plus
    the exact Hessian of the group norm. Returns ``(g_β (B, 2k), g_θ (km,),
    H_ββ (B, 2k, 2k), H_βθ (B, 2k, km), H_θθ (km, km), damping scales of β
    and θ, off mask (B, 2k), H_ββ and H_βθ without second-order terms)``.
    """
    psic, pdd, U, V, H0, H2 = basis
    B, N, k = psic.shape
    m = theta.shape[1]
    off2 = np.concatenate([off, off], axis=1)
    Th2 = np.concatenate([theta, theta], axis=0)             # (2k, m)
    RT = R @ theta.T                                         # (B, N, k)
    AT = A @ theta.T
    RT2 = np.concatenate([RT, RT], axis=2)
    AT2 = np.concatenate([AT, AT], axis=2)
    gB = -2.0 * np.sum(U * RT2, axis=1) + (2.0 * lambda2) * np.sum(V * AT2, axis=1)  # (B, 2k)
    gB[off2] = 0.0
    nrm = np.linalg.norm(theta, axis=1)
    safe = np.maximum(nrm, 1e-300)
    ut = theta / safe[:, None]
    X = psic.reshape(-1, k)
    Xdd = pdd.reshape(-1, k)
    gT = (-2.0 * (X.T @ R.reshape(-1, m)) + (2.0 * lambda2) * (Xdd.T @ A.reshape(-1, m))
          + lambda1 * ut)
    TT = Th2 @ Th2.T
    Ut = U.transpose(0, 2, 1)
    Vt = V.transpose(0, 2, 1)
    Hgn = 2.0 * (Ut @ U + lambda2 * (Vt @ V)) * TT[None]      # (B, 2k, 2k)
    # second-order terms: −2 Σ_t (Rθ_j) ψ_ββ + 2λ2 Σ_t (Aθ_j) ψ̈_ββ, per feature
    h = (-2.0 * np.einsum("sbnk,bnk->sbk", H0, RT)
         + (2.0 * lambda2) * np.einsum("sbnk,bnk->sbk", H2, AT))                    # (3, B, k)
    j = np.arange(k)
    Hbb = Hgn.copy()
    Hbb_gn = Hgn.copy()
    Hbb[:, j, j] += h[0]
    Hbb[:, j, j + k] += h[1]
    Hbb[:, j + k, j] += h[1]
    Hbb[:, j + k, j + k] += h[2]
    M = Ut @ psic + lambda2 * (Vt @ pdd)                     # (B, 2k, k)
    K = 2.0 * M[:, :, :, None] * Th2[None, :, None, :]        # (B, 2k, k, m)
    K_gn = K.reshape(B, 2 * k, k * m).copy()
    # ∂²f/∂β_a∂θ_{j,i} (same feature): −2 Σ_t R_i U_a + 2λ2 Σ_t A_i V_a
    E = -2.0 * (Ut @ R) + (2.0 * lambda2) * (Vt @ A)         # (B, 2k, m)
    K[:, j, j, :] += E[:, :k]
    K[:, j + k, j, :] += E[:, k:]
    K = K.reshape(B, 2 * k, k * m)
    K[off2] = 0.0
    K_gn[off2] = 0.0
    G = X.T @ X + lambda2 * (Xdd.T @ Xdd)
    Htt = _kron_eye(2.0 * G, m)
    curv = (lambda1 / safe)[:, None, None] * (eye_m[None] - ut[:, :, None] * ut[:, None, :])
    idx = np.arange(k * m).reshape(k, m)
    Htt[idx[:, :, None], idx[:, None, :]] += curv
    # Marquardt scaling from the (positive) Gauss–Newton diagonal
    dB = np.diagonal(Hgn, axis1=1, axis2=2).copy()
    dT = np.diag(Htt).copy()
    scale = max(float(np.max(dB)) if dB.size else 0.0, float(np.max(dT)), 1e-300)
    dB = np.where(off2, 1.0, np.maximum(dB, 1e-12 * scale))
    dT = np.maximum(dT, 1e-12 * scale)
    # switched-off pairs: no coupling, unit diagonal (their step is zero)
    bi = np.arange(2 * k)
    offm = off2[:, :, None] | off2[:, None, :]
    Hbb = np.where(offm, 0.0, Hbb)
    Hbb[:, bi, bi] = np.where(off2, 1.0, Hbb[:, bi, bi])
    Hbb_gn = np.where(offm, 0.0, Hbb_gn)
    Hbb_gn[:, bi, bi] = np.where(off2, 1.0, Hbb_gn[:, bi, bi])
    return gB, gT.ravel(), Hbb, K, Htt, dB, dT, off2, Hbb_gn, K_gn
