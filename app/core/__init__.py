"""Numerics of lsdp-studio: sparse, ranked movement primitives (Koç & Peters 2019).

Everything here is pure numerics (no files, GUI or processes):

- :mod:`~app.core.fit.basis` — Gaussian RBF design matrices Ψ, Ψ̇, Ψ̈ (:func:`rbf_design`).
- :mod:`~app.core.fit.enet` — the multi-task Elastic Net of eq. (1) (:func:`elastic_net`).
- :mod:`~app.core.lsdp` — :class:`LSDP` (Algorithm 1) and :class:`CoupledLSDP` (Algorithm 2).
- :mod:`~app.core.rank.ranking` — :func:`regularisation_path` → :class:`Ranking` of the features.
- :mod:`~app.core.baselines` — :class:`DMP` and :class:`RidgeRBF`.
- :mod:`~app.core.model.primitive` — :class:`Primitive`, the learned model and its JSON file.
- :mod:`~app.core.model.metrics` — Table-1 metrics, the smoothness :func:`frontier`, :func:`check_limits`.
- :mod:`~app.core.evaluate.compare` — :func:`compare` (Table 1 rows) and :func:`format_table`.
- :mod:`~app.core.model.validation` — the one ``(t, q)`` input check all estimators use.
"""

from app.core.baselines import DMP, RidgeRBF, dmp_imitate, dmp_rollout
from app.core.fit.basis import rbf_design
from app.core.evaluate.compare import compare, format_table
from app.core.fit.enet import elastic_net
from app.core.lsdp import LSDP, CoupledLSDP
from app.core.evaluate.frontier import (
    FrontierCurve,
    frontier,
    frontier_curve,
    frontier_ratio,
    smoothing_spline_at,
)
from app.core.evaluate.joint_limits import LimitReport, LimitViolation, check_limits
from app.core.model.metrics import (
    acceleration_norm,
    n_parameters,
    parameter_label,
    peak_acceleration,
    peak_velocity,
    residual_norm,
    table1,
    velocity_norm,
)
from app.core.model.primitive import Primitive, PrimitiveError
from app.core.rank.ranking import Ranking, regularisation_path

__all__ = [
    "LSDP",
    "CoupledLSDP",
    "elastic_net",
    "Ranking",
    "regularisation_path",
    "DMP",
    "RidgeRBF",
    "dmp_imitate",
    "dmp_rollout",
    "rbf_design",
    "compare",
    "format_table",
    "FrontierCurve",
    "LimitReport",
    "LimitViolation",
    "acceleration_norm",
    "check_limits",
    "frontier",
    "frontier_curve",
    "frontier_ratio",
    "n_parameters",
    "parameter_label",
    "peak_acceleration",
    "peak_velocity",
    "residual_norm",
    "smoothing_spline_at",
    "table1",
    "velocity_norm",
    "Primitive",
    "PrimitiveError",
]
