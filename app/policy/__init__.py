"""Policies over task conditions: θ interpolated between demonstrations (Koç & Peters 2019).

A layer above :mod:`app.core` (cLSDP's shared features and per-demonstration
θ) and :mod:`app.robots` (forward kinematics for frame conditions):

- :mod:`~app.policy.conditions` — what a condition is (start / end posture,
  a frame's position at a time, user values) and computing it per demonstration.
- :mod:`~app.policy.regression` — ridge or a Gaussian process (scikit-learn) from c to [θ; intercepts].
- :mod:`~app.policy.policy` — :class:`Policy`: fit, leave-one-demonstration-out
  choice of the estimator and the correction, query → an ordinary
  :class:`~app.core.Primitive`, draws from the predictive distribution.
- :mod:`~app.policy.correction` — meeting a start / end posture exactly: the
  closed-form least change in one of three metrics.
- :mod:`~app.policy.policy_file` — the versioned, bounded JSON policy file.
- :mod:`~app.policy.service` — the services ``lsdp policy fit`` / ``query`` call.
"""

from app.policy.conditions import Condition, ConditionError, conditions_of, parse_condition, read_condition_csv
from app.policy.policy import Policy, Query, fit_policy, lodo_errors, pin_posture, relative_residual
from app.policy.policy_file import policy_from_dict, policy_from_json, policy_to_dict, policy_to_json
from app.policy.service import PolicyFitOptions, fit_policy_from_demonstrations, query_policy
from app.policy.validate import PolicyError

__all__ = [
    "Condition", "ConditionError", "conditions_of", "parse_condition", "read_condition_csv",
    "Policy", "Query", "fit_policy", "lodo_errors", "pin_posture", "relative_residual",
    "policy_from_dict", "policy_from_json", "policy_to_dict", "policy_to_json",
    "PolicyFitOptions", "fit_policy_from_demonstrations", "query_policy", "PolicyError",
]
