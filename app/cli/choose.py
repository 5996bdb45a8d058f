"""The λ-choice options of ``lsdp train``: --target-residual, --choose knee|cv (not a command).

``lsdp train`` calls :func:`add_choice_options` on its parser and hands
:func:`choice_options` of its arguments to :func:`app.jobs.choose.choose_lambdas`
before it fits: when one of the options is given, the λ's are chosen there (by
bisection on λ2 and λ1, or by a small parallel sweep) and ``lsdp train`` fits at them
as if the user had typed them.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from app.cli.common import positive_int

if TYPE_CHECKING:
    from app.jobs.choose import ChoiceOptions


def add_choice_options(p: argparse.ArgumentParser) -> None:
    """Add --target-residual, --choose, --lambda1-grid, --lambda2-grid, --cv-folds and --jobs to ``p``."""
    from app.cli.sweep import grid

    g = p.add_argument_group("λ chosen for you (lsdp, clsdp)")
    g.add_argument("--target-residual", metavar="TOL",
                   help="a fit within TOL: '0.5%%' of the signal norm or '0.01rad' RMS (in the units "
                        "of the data); the smoothest λ2 that can reach it, then the sparsest λ1 there "
                        "(with --lambda2: the sparsest λ1 at that λ2)")
    g.add_argument("--choose", choices=("knee", "cv"),
                   help="knee: the corner of the trade-off over --lambda2-grid (more smoothness starts "
                        "to cost much more residual); cv: cross-validation over --lambda1-grid "
                        "(leave one demonstration out for clsdp; sample folds for one demonstration), "
                        "one-standard-error rule")
    g.add_argument("--lambda1-grid", type=grid, metavar="A:B:n",
                   help="λ1 values for --choose (default: the given --lambda1 for knee; 1e-4:0.3:8 "
                        "scale-free, 1e-3:10:8 raw, for cv)")
    g.add_argument("--lambda2-grid", type=grid, metavar="C:D:m",
                   help="λ2 values for --choose (default: 1e-8:1e-3:11 for knee; the given --lambda2 for cv)")
    g.add_argument("--cv-folds", type=positive_int, default=5, metavar="K",
                   help="sample folds when there is one demonstration (default 5)")
    g.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="parallel fits for --choose (joblib processes; -1 = all cores; default 1)")


def choice_options(args: argparse.Namespace) -> ChoiceOptions:
    """The λ-choice options of parsed ``lsdp train`` arguments."""
    from app.jobs.choose import ChoiceOptions

    return ChoiceOptions(target_residual=getattr(args, "target_residual", None), rule=getattr(args, "choose", None),
                         lambda1_grid=getattr(args, "lambda1_grid", None),
                         lambda2_grid=getattr(args, "lambda2_grid", None),
                         cv_folds=getattr(args, "cv_folds", 5), jobs=getattr(args, "jobs", 1))
