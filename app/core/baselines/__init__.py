"""The paper's baselines: :class:`~app.core.baselines.dmp.dmp.DMP` and the l2-regularised RBF regression."""
