"""The paper's baselines: :class:`DMP` (:mod:`~app.core.baselines.dmp`) and :class:`RidgeRBF` (:mod:`~app.core.baselines.ridge`)."""

from app.core.baselines.dmp import DMP, dmp_imitate
from app.core.baselines.ridge import RidgeRBF, ridge_solve
from app.core.model.rollout import dmp_rollout

__all__ = ["DMP", "RidgeRBF", "dmp_imitate", "dmp_rollout", "ridge_solve"]
