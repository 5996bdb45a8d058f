"""Compiled kernel of the quasi-Newton feature step's objective (eq. (1) and its gradient).

The feature step of cLSDP's coarse phase (and of every ``optimizer="l-bfgs-b"``
or ``"bfgs"`` fit) evaluates eq. (1) and its gradient a few thousand times on
arrays of a few ten thousand entries (B blocks × k features × N samples). In
numpy that is ~16 elementwise passes plus four batched products, each of which
writes its full (B, k, N) temporary: the arithmetic is cheap, the passes over
memory are not. This kernel, compiled by numba, does the same arithmetic in
one pass per block and feature, without temporaries; numpy keeps the part it
does best, the vectorised exponential (:func:`app.core.fit.engine._grads_beta`).

Floating point: the loops may be reassociated and contracted (fused
multiply–add) by the compiler, so results differ from the numpy expressions
in the last bits; there are no approximations of functions, and NaN and
infinity keep their meaning (no ``nnan``/``ninf`` fast-math flags). IEEE
exceptions are not raised in compiled code, so nothing here can emit a
floating-point warning.

The compiled code is cached next to this file (or in numba's user cache
directory) so that only the first fit on a machine pays the compilation
(about 1.5 s); where no cache location is writable, or the cache is damaged
and cannot be rewritten, the kernels are compiled per process instead.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from numba import njit
from numba.core.errors import NumbaError
from numpy.typing import NDArray

__all__ = ["objective_kernel", "offsets_kernel"]

FloatArray = NDArray[np.float64]

#: LLVM fast-math flags: reassociation, contraction, approximate reciprocals,
#: no signed zeros. Not "nnan"/"ninf" (a non-finite value must stay visible)
#: and not "afn" (no approximate exp/sqrt).
_FASTMATH = {"reassoc", "contract", "arcp", "nsz"}


def _objective_kernel(U: FloatArray, P: FloatArray, S: FloatArray, Yb: FloatArray,
                      theta: FloatArray, lambda1: float, lambda2: float, center: bool
                      ) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """Eq. (1) and its gradient from the scaled offsets and the Gaussians.

    Parameters
    ----------
    U : ndarray, shape (B, k, N)
        ``u = (t − μ) / σ²`` per block, feature and sample.
    P : ndarray, shape (B, k, N)
        ``ψ = exp(−u² σ² / 2)`` (not centred).
    S : ndarray, shape (B, k)
        Widths σ².
    Yb : ndarray, shape (B, N, m)
        Data per block, centred over time if ``center``.
    theta : ndarray, shape (k, m)
    lambda1, lambda2 : float
    center : bool
        Fitted intercept: the residual is centred over time (equivalent to
        centring Ψ's columns, since Y is centred).

    Returns
    -------
    (f, ∂f/∂μ (B, k), ∂f/∂log σ² (B, k), ∂f/∂θ (k, m))
    """
    B, k, N = U.shape
    m = theta.shape[1]
    gC = np.zeros((B, k))
    gS = np.zeros((B, k))
    gT = np.zeros((k, m))
    D = np.empty((k, N))            # ψ̈ of the current block
    R = np.empty((m, N))            # residual Y − Ψθ of the current block
    A = np.empty((m, N))            # acceleration Ψ̈θ
    rr = np.empty(N)
    ra = np.empty(N)
    c2 = 2.0 * lambda2
    f = 0.0
    for b in range(B):
        for i in range(m):
            for n in range(N):
                R[i, n] = Yb[b, n, i]
                A[i, n] = 0.0
        for j in range(k):
            inv = 1.0 / S[b, j]
            for n in range(N):
                u = U[b, j, n]
                D[j, n] = (u * u - inv) * P[b, j, n]          # ψ̈ = (u² − 1/σ²) ψ
            for i in range(m):
                th = theta[j, i]
                for n in range(N):
                    R[i, n] -= th * P[b, j, n]
                    A[i, n] += th * D[j, n]
        if center:
            for i in range(m):
                s = 0.0
                for n in range(N):
                    s += R[i, n]
                s /= N
                for n in range(N):
                    R[i, n] -= s
        for i in range(m):
            for n in range(N):
                f += R[i, n] * R[i, n] + lambda2 * A[i, n] * A[i, n]
        for j in range(k):
            inv = 1.0 / S[b, j]
            for n in range(N):
                rr[n] = 0.0
                ra[n] = 0.0
            for i in range(m):
                th = theta[j, i]
                s = 0.0
                for n in range(N):
                    rr[n] += th * R[i, n]
                    ra[n] += th * A[i, n]
                    s += c2 * D[j, n] * A[i, n] - 2.0 * P[b, j, n] * R[i, n]
                gT[j, i] += s
            gc = 0.0
            gs = 0.0
            for n in range(N):
                u = U[b, j, n]
                up = u * P[b, j, n]                            # ∂ψ/∂μ = uψ; 2∂ψ/∂σ² = u²ψ
                g1 = (u * u - 3.0 * inv) * up                  # ∂ψ̈/∂μ = (u² − 3/σ²) uψ
                r1 = -2.0 * rr[n]
                a1 = c2 * ra[n]
                gc += up * r1 + g1 * a1
                gs += u * up * r1 + (u * g1 - 2.0 * inv * D[j, n]) * a1   # 2∂ψ̈/∂σ² = u g1 − 2ψ̈/σ²
            gC[b, j] = gc
            gS[b, j] = gs * 0.5 * S[b, j]                      # ∂/∂log σ² = σ² ∂/∂σ²
    for j in range(k):
        nr = 0.0
        for i in range(m):
            nr += theta[j, i] * theta[j, i]
        nr = np.sqrt(nr)
        f += lambda1 * nr
        if nr > 0:
            for i in range(m):
                gT[j, i] += lambda1 * theta[j, i] / nr
    return f, gC, gS, gT


def _offsets_kernel(t: FloatArray, C: FloatArray, S: FloatArray, U: FloatArray,
                    E: FloatArray) -> None:
    """Fill ``U`` with u = (t − μ)/σ² and ``E`` with the exponent −u²σ²/2 = −(t − μ)²/(2σ²).

    ``t`` (N,), ``C``, ``S`` (B, k); ``U``, ``E`` (B, k, N), written in place.
    The exponential itself is left to numpy, whose vectorised exp is several
    times faster than the scalar one compiled code calls.
    """
    B, k = C.shape
    N = t.shape[0]
    for b in range(B):
        for j in range(k):
            inv = 1.0 / S[b, j]
            h = -0.5 * S[b, j]
            c = C[b, j]
            for n in range(N):
                u = (t[n] - c) * inv
                U[b, j, n] = u
                E[b, j, n] = h * u * u


def _compile(fn: Callable[..., Any], cache: bool = True) -> Callable[..., Any]:
    """``fn`` compiled, with caching unless ``cache`` is False or no cache location is writable."""
    if cache:
        try:
            return njit(cache=True, nogil=True, fastmath=_FASTMATH)(fn)
        except RuntimeError:   # numba: "cannot cache function …: no locator available"
            pass
    return njit(cache=False, nogil=True, fastmath=_FASTMATH)(fn)


class _Kernel:
    """A compiled function that survives a damaged on-disk cache.

    numba raises (``EOFError``, an unpickling error) instead of recompiling
    when a cache file is truncated or corrupt, e.g. after a process was
    killed while writing it (numba issue #10434). On the first call such an
    error empties the cache index and compiles afresh (saving a good copy for
    later processes); if that fails too, this process compiles without cache.
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.py_func = fn
        self._fn = _compile(fn)
        self._checked = False
        self.__doc__ = fn.__doc__

    def __call__(self, *args: Any) -> Any:
        if self._checked:
            return self._fn(*args)
        try:
            out = self._fn(*args)
        except NumbaError:           # a compile error is a bug here, not a damaged cache
            raise
        except Exception:
            try:
                self._fn._cache.flush()          # type: ignore[attr-defined]
                self._fn = _compile(self.py_func)
                out = self._fn(*args)
            except Exception:
                self._fn = _compile(self.py_func, cache=False)
                out = self._fn(*args)
        self._checked = True
        return out

    @property
    def cached(self) -> bool:
        """Whether the compiled code is cached on disk."""
        return type(getattr(self._fn, "_cache", None)).__name__ not in ("NullCache", "NoneType")


objective_kernel = _Kernel(_objective_kernel)
offsets_kernel = _Kernel(_offsets_kernel)
