"""Evaluation: the smoothness frontier, limit checks, comparisons, cross-validation, λ selection, stability."""
