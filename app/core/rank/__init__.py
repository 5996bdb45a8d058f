"""Ranking the features: the regularisation path, entry / contribution order, top-k."""
