"""Policy search on a primitive's ranked parameters against a task (the paper's purpose for the ranking).

- :mod:`~app.improve.subset` — ``--params top:K|bottom:K|random:K|all`` from the ranking, the search vector;
- :mod:`~app.improve.search` — CMA-ES (``cma``) and PI^BB (dmpbbo's reward-weighted averaging);
- :mod:`~app.improve.service` — ``lsdp improve``: the improved model file with its provenance.

Layering: improve sits above :mod:`app.tasks` (which sits above core and robots).
"""

from app.improve.search import METHODS, SearchOptions, SearchResult, run_search
from app.improve.service import ImproveOptions, ImproveResult, improve_file, improve_primitive, write_curve
from app.improve.subset import PARAM_MODES, ParameterSubset, parse_params, primitive_with, select_features

__all__ = ["METHODS", "SearchOptions", "SearchResult", "run_search", "ImproveOptions", "ImproveResult",
           "improve_file", "improve_primitive", "write_curve", "PARAM_MODES", "ParameterSubset", "parse_params",
           "select_features", "primitive_with"]
