"""Fitting: the basis Ψ, the Elastic Net, the LM / L-BFGS engine, start grids, scaling, kernels.

Nothing here knows a :class:`~app.core.model.primitive.Primitive`: these are the
solvers that :mod:`app.core.estimator` and :mod:`app.core.lsdp` compose.
"""
