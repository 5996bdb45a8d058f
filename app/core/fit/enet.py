"""Weighted multi-task Elastic Net of eq. (1) for fixed features.

For fixed features Ψ (N × k) and their second time derivatives Ψ̈ (N × k),
eq. (1) of Koç & Peters (2019) is, for θ (k × m),

    F(θ) = ‖Y − Ψθ‖²_F + λ1 Σ_j w_j ‖θ_j‖_2 + λ2 ‖Ψ̈θ‖²_F            (1)

where θ_j is row j of θ (one feature, across all m output columns), and the
optional feature weights w_j (default 1) make it a *weighted* group penalty.

The Lasso transform
-------------------
With the augmented data ``X = [Ψ; √λ2 Ψ̈]`` (2N × k) and ``Ỹ = [Y; 0]``
(2N × m), ``‖Ỹ − Xθ‖²_F = ‖Y − Ψθ‖²_F + λ2 ‖Ψ̈θ‖²_F``, so eq. (1) is exactly a
multi-task (group) Lasso. No Zou–Hastie (1 + λ2) rescaling is applied: that
rescaling does not minimise eq. (1).

scikit-learn's :class:`~sklearn.linear_model.MultiTaskLasso` minimises
``(1 / (2 n_rows)) ‖Ỹ − Xθ‖²_F + alpha ‖θ‖_21`` where ``n_rows`` is the number of
rows of the matrix it is given. Multiplying by ``2 n_rows`` gives eq. (1), so

    alpha = λ1 / (2 · n_rows)

(weights enter by scaling column j of X by 1/w_j and un-scaling θ_j). With
``compress=False`` sklearn is given the augmented matrix itself and
``n_rows = 2N``. With ``compress=True`` (default) it is given the equivalent
k × k problem ``X̃ = diag(√e) Vᵀ``, ``Ỹc = diag(1/√e) Vᵀ Xᵀ Ỹ`` built from the
eigen-decomposition ``XᵀX = V diag(e) Vᵀ``: it has the same XᵀX and XᵀỸ, hence
the same minimiser of eq. (1) and a cost that differs only by a constant, and
``n_rows = k`` (the number of retained eigenvalues). Either way the λ's a user
sets are the λ's of eq. (1).

Optimality
----------
Coordinate descent on strongly correlated features stops at its iteration cap
long before the *support* is right (tiny, unconverged rows survive; see
METHOD-NOTES #1). The result is therefore polished: an active-set Newton
method on the smooth restriction of eq. (1) to the non-zero rows, rows that
collapse to zero are dropped, zero rows that violate the optimality condition
``‖2 (Xᵀ(Ỹ − Xθ))_j‖ ≤ λ1 w_j`` are added back, until the conditions of
eq. (1) hold (checked by :func:`kkt_violation`). Only then is the number of
non-zero rows meaningful.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import MultiTaskLasso

__all__ = [
    "ENetResult",
    "elastic_net",
    "enet_cost",
    "kkt_violation",
    "sklearn_alpha",
    "gram",
    "compress_gram",
    "as_problem",
    "newton_active",
    "group_newton_solve",
]

FloatArray = NDArray[np.float64]


#: Relative optimality violation (:func:`kkt_violation`) below which a warm
#: start skips coordinate descent and is polished by Newton directly.
WARM_KKT = 1e-3


def sklearn_alpha(lambda1: float, n_rows: int) -> float:
    """scikit-learn ``alpha`` for eq. (1)'s λ1 on a matrix with ``n_rows`` rows.

    ``alpha = λ1 / (2 n_rows)``; for the plain augmented matrix n_rows = 2N.
    """
    return float(lambda1) / (2.0 * n_rows)


@dataclass
class ENetResult:
    """Solution of eq. (1) for fixed features.

    Attributes
    ----------
    theta : ndarray, shape (k, m)
        Coefficients; rows of zeros are pruned features.
    active : ndarray of bool, shape (k,)
        Rows that are non-zero.
    cost : float
        Value of eq. (1) at ``theta``.
    kkt : float
        Relative violation of the optimality conditions (0 = optimal).
    n_iter : int
        Coordinate-descent epochs used by scikit-learn.
    n_newton : int
        Newton steps of the polish.
    """

    theta: FloatArray
    active: NDArray[np.bool_]
    cost: float
    kkt: float
    n_iter: int
    n_newton: int

    @property
    def n_features(self) -> int:
        """Number of non-zero rows (surviving features)."""
        return int(self.active.sum())


def gram(
    Psi: FloatArray, Psi_dd: FloatArray, Y: FloatArray, lambda2: float
) -> tuple[FloatArray, FloatArray, float]:
    """``G = ΨᵀΨ + λ2 Ψ̈ᵀΨ̈`` (k × k), ``b = ΨᵀY`` (k × m) and ``‖Y‖²_F``."""
    G = Psi.T @ Psi + lambda2 * (Psi_dd.T @ Psi_dd)
    return G, Psi.T @ Y, float(np.sum(Y * Y))


def as_problem(Psi: ArrayLike, Psi_dd: ArrayLike, Y: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Ψ (N, k), Ψ̈ (N, k), Y (N, m))`` as float arrays; a 1-D Y becomes one column."""
    Psi = np.asarray(Psi, float)
    Psi_dd = np.asarray(Psi_dd, float)
    Y = np.asarray(Y, float)
    if Y.ndim == 1:
        Y = Y[:, None]
    return Psi, Psi_dd, Y


def compress_gram(G: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The k × k problem with the same ``XᵀX = G`` and ``XᵀỸ = b`` (module docstring).

    With ``G = V diag(e) Vᵀ`` (eigenvalues below 1e-13 of the largest
    dropped): ``X̃ = diag(√e) Vᵀ`` and ``Ỹ = diag(1/√e) Vᵀ b``.
    """
    e, V = np.linalg.eigh(G)
    keep = e > e.max() * 1e-13
    e, V = e[keep], V[:, keep]
    return np.sqrt(e)[:, None] * V.T, (V.T @ b) / np.sqrt(e)[:, None]


def _cost_g(G: FloatArray, b: FloatArray, yy: float, theta: FloatArray,
            lambda1: float, w: FloatArray) -> float:
    quad = yy - 2.0 * np.sum(theta * b) + np.sum(theta * (G @ theta))
    return float(quad + lambda1 * np.sum(w * np.linalg.norm(theta, axis=1)))


def enet_cost(Psi: FloatArray, Psi_dd: FloatArray, Y: FloatArray, theta: FloatArray,
              lambda1: float, lambda2: float, weights: FloatArray | None = None) -> float:
    """Value of eq. (1): ``‖Y − Ψθ‖² + λ1 Σ w_j‖θ_j‖ + λ2 ‖Ψ̈θ‖²``."""
    w = np.ones(theta.shape[0]) if weights is None else np.asarray(weights, float)
    r = Y - Psi @ theta
    a = Psi_dd @ theta
    return float(np.sum(r * r) + lambda1 * np.sum(w * np.linalg.norm(theta, axis=1))
                 + lambda2 * np.sum(a * a))


def _kkt_g(G: FloatArray, b: FloatArray, theta: FloatArray, lambda1: float,
           w: FloatArray) -> float:
    if theta.shape[0] == 0:  # no features: nothing to violate
        return 0.0
    grad = 2.0 * (G @ theta - b)
    nrm = np.linalg.norm(theta, axis=1)
    act = nrm > 0
    scale = max(lambda1 * float(np.max(w)), float(np.max(np.abs(2.0 * b))), 1e-300)
    viol = 0.0
    if np.any(act):
        sub = grad[act] + lambda1 * w[act, None] * theta[act] / nrm[act, None]
        viol = float(np.max(np.linalg.norm(sub, axis=1)))
    if np.any(~act):
        g0 = np.linalg.norm(grad[~act], axis=1) - lambda1 * w[~act]
        viol = max(viol, float(np.max(g0)))
    return max(viol, 0.0) / scale


def kkt_violation(Psi: FloatArray, Psi_dd: FloatArray, Y: FloatArray, theta: FloatArray,
                  lambda1: float, lambda2: float, weights: FloatArray | None = None) -> float:
    """Relative violation of the optimality conditions of eq. (1).

    For non-zero rows ``g_j + λ1 w_j θ_j/‖θ_j‖ = 0``; for zero rows
    ``‖g_j‖ ≤ λ1 w_j``, with ``g = 2(ΨᵀΨθ + λ2Ψ̈ᵀΨ̈θ − ΨᵀY)`` the gradient of the
    smooth part. Returns the largest violation divided by
    ``max(λ1 max w, ‖2ΨᵀY‖_max)``; 0 means optimal.
    """
    G, b, _ = gram(Psi, Psi_dd, Y, lambda2)
    w = np.ones(theta.shape[0]) if weights is None else np.asarray(weights, float)
    return _kkt_g(G, b, theta, lambda1, w)


def _block_update(G: FloatArray, grad: FloatArray, theta: FloatArray, j: int,
                  lambda1: float, w: FloatArray) -> FloatArray:
    """Exact minimiser of eq. (1) over row j with all other rows fixed."""
    gj = grad[j] - 2.0 * G[j, j] * theta[j]  # smooth gradient with row j at zero
    gn = float(np.linalg.norm(gj))
    if gn <= lambda1 * w[j] or G[j, j] <= 0:
        return np.zeros_like(theta[j])
    return -gj * (1.0 - lambda1 * w[j] / gn) / (2.0 * G[j, j])


#: Above this many unknowns (rows × columns) a Newton step of the group-lasso problem is
#: solved with its Kronecker structure (:func:`group_newton_solve`) instead of densely.
STRUCTURED_SIZE = 256


def group_hessian(G2: FloatArray, c: FloatArray, U: FloatArray) -> FloatArray:
    """The dense (k·m, k·m) Hessian ``G2 ⊗ I_m + blockdiag_l c_l (I − u_l u_lᵀ)`` of
    :func:`group_newton_solve` (θ raveled row by row)."""
    k, m = U.shape
    eye = np.eye(m)
    H = G2[:, None, :, None] * eye[None, :, None, :]          # G2 ⊗ I_m as (k, m, k, m)
    rows = np.arange(k)
    H[rows, :, rows, :] += c[:, None, None] * (eye[None] - U[:, :, None] * U[:, None, :])
    return H.reshape(k * m, k * m)


def group_newton_solve(G2: FloatArray, c: FloatArray, U: FloatArray, g: FloatArray,
                       structured: bool = False) -> FloatArray:
    """Solve the Newton system of eq. (1) on non-zero rows, using its structure.

    The Hessian of ‖Y − Ψθ‖² + λ2‖Ψ̈θ‖² + λ1 Σ_l w_l ‖θ_l‖ over the non-zero
    rows (θ raveled row by row) is ``H = G2 ⊗ I_m + blockdiag_l c_l (I − u_l u_lᵀ)``
    with G2 = 2(ΨᵀΨ + λ2 Ψ̈ᵀΨ̈) (k, k), c_l = λ1 w_l / ‖θ_l‖ and u_l = θ_l / ‖θ_l‖.
    With M = G2 + diag(c), H = M ⊗ I_m − V diag(c) Vᵀ where V's column l is
    e_l ⊗ u_l, so by the Woodbury identity a solve costs O(k³ + k² m) instead
    of the dense O(k³ m³). Small systems (k·m ≤ :data:`STRUCTURED_SIZE`) are
    solved densely.

    Parameters
    ----------
    G2 : ndarray, shape (k, k)
    c : ndarray, shape (k,)
        Curvature of the group norm per row (≥ 0).
    U : ndarray, shape (k, m)
        Unit rows u_l.
    g : ndarray, shape (k, m)
        Right-hand side.
    structured : bool
        Use the Woodbury form at any size (it is also the cheaper one for
        small k·m when every c_l > 0, as on the non-zero rows of θ).

    Returns
    -------
    ndarray, shape (k, m)
        H⁻¹ g. Raises ``numpy.linalg.LinAlgError`` when H is singular.
    """
    k, m = g.shape
    if (k * m <= STRUCTURED_SIZE and not structured) or m == 1:
        if m == 1:  # (I − u uᵀ) = 0: the group norm has no curvature
            return np.linalg.solve(G2, g)
        return np.linalg.solve(group_hessian(G2, c, U), g.ravel()).reshape(k, m)
    M = G2.copy()
    M.flat[::k + 1] += c
    Mi = np.linalg.inv(M)
    x = Mi @ g
    on = c > 0
    if not np.any(on):
        return x
    if on.all():   # every row curved (θ* on its support): no masks
        Mo, Uo, W = Mi, U, Mi * (U @ U.T)
    else:
        Mo, Uo = Mi[:, on], U[on]
        W = Mi[np.ix_(on, on)] * (Uo @ Uo.T)
    W.flat[::W.shape[0] + 1] -= 1.0 / c[on]
    z = np.linalg.solve(W, -np.einsum("ij,ij->i", Uo, x[on]))
    return x + Mo @ (Uo * z[:, None])


def newton_active(G: FloatArray, b: FloatArray, theta: FloatArray, lambda1: float,
                  w: FloatArray, *, tol: float = 1e-10, max_steps: int = 20,
                  max_newton_size: int = 1500) -> tuple[FloatArray, int, bool]:
    """Damped Newton on the non-zero rows of θ for eq. (1) (smooth there).

    Rows whose norm collapses (below 1e-10 of the largest) are set to zero.
    Returns ``(theta, steps, converged)``; zero rows are left untouched, so
    this is exact only together with the checks of :func:`_newton_polish`.
    """
    theta = theta.copy()
    m = theta.shape[1]
    steps = 0
    act = np.flatnonzero(np.any(theta != 0, axis=1))
    Ga = G[np.ix_(act, act)]
    ba = b[act]
    wa = w[act]
    Ta = theta[act]

    def fval(T: FloatArray) -> float:
        return float(np.sum(T * (Ga @ T - 2.0 * ba)) + lambda1 * np.sum(wa * np.linalg.norm(T, axis=1)))

    converged = act.size == 0
    if act.size * m > max_newton_size:
        # dense Newton would cost O((k m)^3); leave such (unpruned, early)
        # problems to coordinate descent and the block checks
        return theta, 0, False
    f0 = fval(Ta) if act.size else 0.0
    gscale = max(float(np.max(np.abs(ba))) if act.size else 0.0, lambda1, 1e-300)
    while steps < max_steps and act.size:
        na = np.linalg.norm(Ta, axis=1)
        U = Ta / na[:, None]
        g = 2.0 * (Ga @ Ta - ba) + lambda1 * wa[:, None] * U
        if float(np.max(np.abs(g))) <= tol * gscale:
            converged = True
            break
        steps += 1
        try:
            step = group_newton_solve(2.0 * Ga, lambda1 * wa / na, U, g)
        except np.linalg.LinAlgError:
            H = group_hessian(2.0 * Ga, lambda1 * wa / na, U)
            step = np.linalg.lstsq(H, g.ravel(), rcond=None)[0].reshape(Ta.shape)
        a = 1.0
        slack = 1e-13 * max(abs(f0), 1.0)
        while True:
            trial = Ta - a * step
            f1 = fval(trial)
            if f1 <= f0 + slack or a < 1e-6:
                break
            a *= 0.25
        if f1 > f0 + slack:
            converged = True  # no progress possible: at the optimum to roundoff
            break
        Ta, f0 = trial, f1
        nn = np.linalg.norm(Ta, axis=1)
        dead = nn <= 1e-10 * max(float(nn.max()), 1e-300)
        if np.any(dead):  # a row collapsed: drop it and restart on the rest
            Ta[dead] = 0.0
            keep = ~dead
            act, Ta, wa = act[keep], Ta[keep], wa[keep]
            Ga = G[np.ix_(act, act)]
            ba = b[act]
            f0 = fval(Ta)
        if a * float(np.max(np.abs(step))) <= tol * max(float(np.max(np.abs(Ta))) if Ta.size else 0.0, 1e-300):
            converged = True
            break
    theta[:] = 0.0
    if act.size:
        theta[act] = Ta
    return theta, steps, converged


def _newton_polish(G: FloatArray, b: FloatArray, theta: FloatArray,
                   lambda1: float, w: FloatArray, *, tol: float, max_steps: int
                   ) -> tuple[FloatArray, int]:
    """Exact solution of eq. (1) from a near-optimal start (active-set Newton).

    Alternates (i) exact block updates that zero rows whose optimum given the
    others is zero, (ii) damped Newton on the non-zero rows (eq. (1) is smooth
    there, :func:`newton_active`), and (iii) exact block updates of zero rows
    that violate ``‖g_j‖ ≤ λ1 w_j``, until no row changes.
    """
    theta = theta.copy()
    steps = 0
    thr = 1e-10 * max(lambda1 * float(np.max(w)), float(np.max(np.abs(2.0 * b))), 1e-300)
    for _ in range(100):
        grad = 2.0 * (G @ theta - b)
        # (i) rows whose block optimum is zero (one at a time, exact)
        for j in np.flatnonzero(np.any(theta != 0, axis=1)):
            gj = grad[j] - 2.0 * G[j, j] * theta[j]
            if np.linalg.norm(gj) <= lambda1 * w[j]:
                grad -= 2.0 * np.outer(G[:, j], theta[j])
                theta[j] = 0.0
        # (ii) Newton on the rest
        theta, s, _ = newton_active(G, b, theta, lambda1, w, tol=tol,
                                    max_steps=max(max_steps - steps, 1))
        steps += s
        # (iii) zero rows violating the optimality condition enter
        grad = 2.0 * (G @ theta - b)
        zero = np.flatnonzero(~np.any(theta != 0, axis=1))
        changed = False
        if zero.size:
            viol = np.linalg.norm(grad[zero], axis=1) - lambda1 * w[zero]
            bad = zero[viol > thr]
            for j in bad[np.argsort(-viol[viol > thr])][:10]:
                grad = 2.0 * (G @ theta - b)
                theta[j] = _block_update(G, grad, theta, j, lambda1, w)
                changed = True
        # rows the Newton step left that should be zero
        grad = 2.0 * (G @ theta - b)
        for j in np.flatnonzero(np.any(theta != 0, axis=1)):
            if np.linalg.norm(grad[j] - 2.0 * G[j, j] * theta[j]) <= lambda1 * w[j]:
                changed = True
                break
        if not changed or steps >= max_steps:
            break
    return theta, steps


def elastic_net(
    Psi: FloatArray,
    Psi_dd: FloatArray,
    Y: FloatArray,
    lambda1: float,
    lambda2: float,
    *,
    weights: FloatArray | None = None,
    theta0: FloatArray | None = None,
    compress: bool = True,
    max_iter: int = 2000,
    tol: float = 1e-6,
    polish: bool = True,
) -> ENetResult:
    """Solve eq. (1) for θ with the features fixed.

    Parameters
    ----------
    Psi : ndarray, shape (N, k)
        Feature matrix Ψ (dimensionless).
    Psi_dd : ndarray, shape (N, k)
        Second time derivatives Ψ̈ (1/s²).
    Y : ndarray, shape (N, m)
        Centred targets (rad for joint angles).
    lambda1, lambda2 : float
        Penalties of eq. (1) (≥ 0); see the module docstring for the
        mapping to scikit-learn's ``alpha``.
    weights : ndarray, shape (k,), optional
        Positive feature weights w_j of the group penalty (default 1).
    theta0 : ndarray, shape (k, m), optional
        Warm start.
    compress : bool
        Hand sklearn the equivalent k × k problem instead of the 2N × k
        augmented one (same minimiser, much cheaper epochs).
    max_iter, tol : int, float
        Passed to :class:`~sklearn.linear_model.MultiTaskLasso`.
    polish : bool
        Run the active-set Newton polish so that the optimality conditions
        hold (recommended; the feature count is meaningless otherwise).

    Returns
    -------
    ENetResult
    """
    Psi, Psi_dd, Y = as_problem(Psi, Psi_dd, Y)
    if lambda1 < 0 or lambda2 < 0:
        raise ValueError(f"lambda1 and lambda2 must be >= 0, got {lambda1}, {lambda2}")
    k = Psi.shape[1]
    m = Y.shape[1]
    w = np.ones(k) if weights is None else np.asarray(weights, float)
    if w.shape != (k,) or np.any(~(w > 0)):
        raise ValueError(f"weights must be positive with shape ({k},)")
    G, b, yy = gram(Psi, Psi_dd, Y, lambda2)
    if k == 0:  # no features (all pruned): θ is empty, eq. (1) is ‖Y‖²
        return ENetResult(theta=np.zeros((0, m)), active=np.zeros(0, bool), cost=yy, kkt=0.0,
                          n_iter=0, n_newton=0)
    # weighted problem in scaled variables: θ̃_j = w_j θ_j, X̃_j = X_j / w_j
    Gs = G / np.outer(w, w)
    bs = b / w[:, None]
    n_iter = 0
    theta_s = np.zeros((k, m)) if theta0 is None else np.asarray(theta0, float) * w[:, None]
    # a warm start that already (nearly) meets the optimality conditions, as
    # after a feature step (whose θ is the exact optimum on its support), goes
    # straight to the active-set Newton polish: coordinate descent would only
    # re-confirm it, at the cost of a full scikit-learn fit
    near = (theta0 is not None and polish and lambda1 > 0.0
            and _kkt_g(Gs, bs, theta_s, lambda1, np.ones(k)) <= WARM_KKT)
    if lambda1 == 0.0:
        theta_s = np.linalg.lstsq(Gs, bs, rcond=None)[0]
    elif not near:
        if compress:
            Xs, Ys = compress_gram(Gs, bs)
        else:
            Xs = np.vstack([Psi, np.sqrt(lambda2) * Psi_dd]) / w[None, :]
            Ys = np.vstack([Y, np.zeros_like(Y)])
        n_rows = Xs.shape[0]
        model = MultiTaskLasso(alpha=sklearn_alpha(lambda1, n_rows), fit_intercept=False,
                               max_iter=max_iter, tol=tol, warm_start=theta0 is not None)
        if theta0 is not None:
            model.coef_ = np.ascontiguousarray(theta_s.T)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            model.fit(np.asfortranarray(Xs), Ys)
        theta_s = np.asarray(model.coef_, float).T.copy()
        n_iter = int(model.n_iter_)
    n_newton = 0
    ones = np.ones(k)
    if polish and lambda1 > 0:
        theta_s, n_newton = _newton_polish(Gs, bs, theta_s, lambda1, ones,
                                           tol=1e-12, max_steps=200)
    theta = theta_s / w[:, None]
    active = np.linalg.norm(theta, axis=1) > 0
    return ENetResult(theta=theta, active=active,
                      cost=_cost_g(G, b, yy, theta, lambda1, w),
                      kkt=_kkt_g(G, b, theta, lambda1, w), n_iter=n_iter, n_newton=n_newton)
