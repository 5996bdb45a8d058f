"""Numerics of lsdp-studio: sparse, ranked movement primitives (Koç & Peters 2019).

Everything here is pure numerics (no files, GUI or processes). The rooms, from
the ground up (a room imports only the rooms listed before it):

- :mod:`~app.core.fit` — the solvers: Gaussian RBF design matrices Ψ, Ψ̇, Ψ̈
  (:func:`rbf_design`), the multi-task Elastic Net of eq. (1)
  (:func:`elastic_net`), the LM / L-BFGS engine, start grids, scale-free penalties.
- :mod:`~app.core.model` — :class:`Primitive`, the learned model and its JSON
  file, its bounds, the one ``(t, q)`` input check all estimators use, the DMP
  rollout and the Table-1 metrics of one primitive.
- :mod:`~app.core.rank` — :func:`regularisation_path` → :class:`Ranking` of the
  features, entry / contribution order, top-k.
- :mod:`~app.core.baselines` — :class:`DMP` and :class:`RidgeRBF`.
- :mod:`~app.core.estimator`, :mod:`~app.core.lsdp` — :class:`LSDP`
  (Algorithm 1) and :class:`CoupledLSDP` (Algorithm 2), which compose the rooms above.
- :mod:`~app.core.evaluate` — the smoothness :func:`frontier`,
  :func:`check_limits`, :func:`compare` (Table 1 rows) and :func:`format_table`,
  cross-validation, λ selection, ranking stability and θ perturbation.

Code outside ``app.core`` imports these names from ``app.core`` (or, to keep an
import light, from the one submodule that defines them, never a private name).
"""

from app.core.baselines import DMP, RidgeRBF, dmp_imitate, dmp_rollout
from app.core.evaluate.compare import compare, format_table
from app.core.evaluate.frontier import (
    FrontierCurve,
    frontier,
    frontier_curve,
    frontier_ratio,
    smoothing_spline_at,
)
from app.core.evaluate.joint_limits import LimitReport, LimitViolation, check_limits
from app.core.evaluate.perturb import perturb_family, theta_std
from app.core.evaluate.stability import Stability, ranking_stability
from app.core.fit.basis import rbf_design
from app.core.fit.enet import elastic_net
from app.core.fit.scaling import lambda1_max
from app.core.lsdp import LSDP, CoupledLSDP, FitWarning, resample_normalised
from app.core.model.limits import MAX_MODEL_BYTES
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
from app.core.model.validation import check_trajectory
from app.core.rank.ranking import Ranking, regularisation_path
from app.core.rank.topk import SubsetProblem, feature_order, keep_top_k, residual_curve, subset_problem

__all__ = [
    "LSDP",
    "CoupledLSDP",
    "FitWarning",
    "resample_normalised",
    "elastic_net",
    "lambda1_max",
    "Ranking",
    "regularisation_path",
    "SubsetProblem",
    "subset_problem",
    "feature_order",
    "keep_top_k",
    "residual_curve",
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
    "check_trajectory",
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
    "Stability",
    "ranking_stability",
    "theta_std",
    "perturb_family",
    "Primitive",
    "PrimitiveError",
    "MAX_MODEL_BYTES",
]
