"""The learned model: :class:`~app.core.model.primitive.Primitive`, its file, its bounds, input checks.

Also the Table-1 numbers of one primitive (:mod:`app.core.model.metrics`) and the
DMP rollout the primitive plays (:mod:`app.core.model.rollout`).
"""
