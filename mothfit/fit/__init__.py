"""The fit: samples -> design -> the sparse logistic regression of Eq. (7) -> theta.json.

=============  =================================================================
``design``     :func:`load_design`: standardized features F (n, 19, p) and labels y
``datafit``    :class:`ConditionalLogit`: the mean NLL of Eq. (5), its derivatives, its dual
``penalty``    :class:`L1`: prox, subdifferential distance, lambda_max
``solvers``    Clarabel through CVXPY, scipy BFGS, the fast prox-Newton; one result type
``path``       :func:`fit_lambda`, :func:`fit_path` (the regularization path, Eq. 7)
``cv``         :func:`cross_validate`: lambda by held-out NLL, then the refit
``audit``      standard errors, the bootstrap over trials, the solvers' agreement
``theta``      theta.json: :func:`load_theta`, :func:`save_theta`, the checks of a theta
``estimation`` :func:`estimate`: the whole fit of ``python -m mothfit.path``, audited
``synthetic``  data from a known theta: a logit problem, a data set in the published format
=============  =================================================================
"""

from .audit import (
    BOOTSTRAP_PERCENTILES,
    OBJECTIVE_RTOL,
    THETA_TOL_BFGS,
    THETA_TOL_EXACT,
    BootstrapResult,
    Replicate,
    SingularInformationWarning,
    bootstrap,
    design_arrays,
    refit_all_solvers,
    solver_agreement,
    standard_errors,
)
from .cv import DEFAULT_CV, CVResult, Fold, cross_validate, fold_arrays, make_folds, recipe_design
from .datafit import ConditionalLogit
from .design import Design, load_design
from .estimation import BOOT_STORE, CV_STORE, Estimate, EstimateConfig, estimate
from .path import (
    DEFAULT_OUT,
    FAST_TOL,
    PAPER_GRID,
    PAPER_GRID_HI,
    PAPER_GRID_LO,
    PAPER_GRID_N,
    PathResult,
    fit_lambda,
    fit_path,
    parse_lambdas,
)
from .penalty import L1
from .synthetic import (
    DEFAULT_DATA_DIR,
    SEED,
    THETA_TRUE,
    LogitProblem,
    SyntheticConfig,
    generate,
    make_logit_problem,
    write_dataset,
)
from .theta import (
    SCHEMA_VERSION,
    STD_RTOL,
    ThetaFile,
    check_grid,
    check_theta,
    grid_record,
    load_theta,
    recorded_data_dir,
    save_theta,
)

__all__ = ["Design", "load_design", "ConditionalLogit", "L1", "PAPER_GRID_LO", "PAPER_GRID_HI",
    "PAPER_GRID_N", "PAPER_GRID", "DEFAULT_OUT", "FAST_TOL", "PathResult", "fit_lambda", "fit_path",
    "parse_lambdas", "DEFAULT_CV", "CVResult", "Fold", "make_folds", "cross_validate", "fold_arrays",
    "recipe_design", "THETA_TOL_EXACT", "THETA_TOL_BFGS", "OBJECTIVE_RTOL", "BOOTSTRAP_PERCENTILES",
    "SingularInformationWarning", "BootstrapResult", "Replicate", "standard_errors", "bootstrap",
    "design_arrays", "refit_all_solvers", "solver_agreement", "SCHEMA_VERSION", "STD_RTOL", "ThetaFile",
    "load_theta", "save_theta", "grid_record", "check_grid", "check_theta", "recorded_data_dir",
    "DEFAULT_DATA_DIR", "SEED", "LogitProblem", "make_logit_problem", "THETA_TRUE", "SyntheticConfig",
    "generate", "write_dataset", "CV_STORE", "BOOT_STORE", "EstimateConfig", "Estimate", "estimate"]
