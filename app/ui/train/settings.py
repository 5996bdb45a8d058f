"""What the Train panel asks for: methods, the estimators' defaults, λ
formatting and :class:`TrainSettings`. No GUI here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

# λ1 / λ1_max at and above which every LSDP/cLSDP fit is empty (every feature pruned, the
# primitive is the data's mean): core's, from the definition of λ1_max
from app.core.estimator import RELATIVE_LAMBDA1_EMPTY
from app.ui.common.text import _esc, _num, format_lambda  # noqa: F401 (the λ formatting the tabs share)

#: Dropdown label → method name stored in the run.
METHODS: dict[str, str] = {
    "LSDP (selected demonstration)": "lsdp",
    "cLSDP (selected set)": "clsdp",
    "DMP (selected demonstration)": "dmp",
    "RidgeRBF (selected demonstration)": "ridge",
}
_METHOD_LABEL = {v: k for k, v in METHODS.items()}

#: Quiet time after the last slider value that counts as "released" (s).
RELEASE_DEBOUNCE_S = 0.3
#: A λ change this soon (s) after a re-fit was stored continues the same drag: the
#: re-fit was a pause, and the next one replaces it in the store (issue 24 #7).
DRAG_SETTLE_S = 2.0

#: Slider ranges (log10 of the penalties as the estimators take them: relative by
#: default, issue 11 — λ1 / λ1_max, λ2 / T⁴). λ1's ends at :data:`RELATIVE_LAMBDA1_EMPTY`
#: (issue 24 #6: above it every fit is empty); a λ typed in the box beyond either end
#: is taken exactly (the slider shows its end).
LOG_L1_RANGE = (-5.0, math.log10(RELATIVE_LAMBDA1_EMPTY))
LOG_L2_RANGE = (-10.0, 0.0)


def method_defaults(method: str) -> dict[str, float]:
    """The estimator's own defaults for ``method``, in the panel's terms.

    The panel never keeps numbers of its own: what a newcomer trains with is
    what ``LSDP()``, ``CoupledLSDP()``, ``DMP()`` and ``RidgeRBF()`` choose
    (see their docstrings for why). Keys: ``log_l1``, ``log_l2`` (log10 of the
    penalties; absent where the method has none), ``n_init``,
    ``init_width_factor``, ``tol``, ``max_iter``, ``n_basis``.
    """
    from app.core import DMP, LSDP, CoupledLSDP, RidgeRBF

    est = {"lsdp": LSDP, "clsdp": CoupledLSDP, "dmp": DMP, "ridge": RidgeRBF}[method]()
    out: dict[str, float] = {}
    for key, attr in (("n_init", "n_init"), ("init_width_factor", "init_width_factor"),
                      ("tol", "tol"), ("max_iter", "max_iter"),
                      ("n_basis", "n_basis"), ("n_basis", "n_features")):
        value = getattr(est, attr, None)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            out[key] = value
    if method in ("lsdp", "clsdp") and getattr(est, "n_init", None) is None:
        out["n_init"] = 0  # the panel's "initial centres" 0 = the adaptive start (core, issue 11)
    for key, attr in (("log_l1", "lambda1"), ("log_l2", "lambda2")):
        value = getattr(est, attr, None)
        if isinstance(value, (int, float)) and value > 0:
            out[key] = round(math.log10(value), 2)
    return out


@dataclass
class TrainSettings:
    """What the Train panel currently asks for.

    Attributes
    ----------
    method : str
        ``"lsdp" | "clsdp" | "dmp" | "ridge"``.
    lambda1, lambda2 : float
        Penalties of eq. (1) (10 ** slider value).
    options : dict
        Passed to the worker through ``store.create_run(..., options)``.
    """

    method: str
    lambda1: float
    lambda2: float
    options: dict[str, Any] = field(default_factory=dict)


def _icon(name: str) -> Any:
    import viser

    return getattr(viser.Icon, name, None)


def default_settings(method: str) -> TrainSettings:
    """The settings a fresh Train panel has for ``method`` (the estimator's
    own defaults, λ's exactly as the estimator has them)."""
    from app.core import DMP, LSDP, CoupledLSDP, RidgeRBF

    est = {"lsdp": LSDP, "clsdp": CoupledLSDP, "dmp": DMP, "ridge": RidgeRBF}[method]()
    d = method_defaults(method)
    options: dict[str, Any] = {}
    if method in ("lsdp", "clsdp"):
        options["tol"] = float(d["tol"])
        options["max_iter"] = int(d["max_iter"])
        if int(d["n_init"]) > 0:
            options["init"], options["n_init"] = "grid", int(d["n_init"])
        else:  # 0: the grid adapts to the movement (n_init=None)
            options["init"], options["n_init"] = "grid", None
        options["init_width_factor"] = float(d["init_width_factor"])
    elif method == "dmp":
        options["n_basis"] = int(d.get("n_basis", 10))
    elif method == "ridge":
        options["n_features"] = int(d.get("n_basis", 10))
    l1 = float(getattr(est, "lambda1", 0.0) or 0.0) if method in ("lsdp", "clsdp") else 0.0
    l2 = float(getattr(est, "lambda2", 0.0) or 0.0) if method in ("lsdp", "clsdp", "ridge") else 0.0
    return TrainSettings(method, l1, l2, options)
