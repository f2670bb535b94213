"""Refining a policy: the LSTD actor-critic of Algorithm 1, and the exact optimizer of Eq. (11).

===================  ===========================================================
``actor_critic``     Algorithm 1's runs (``actor_critic_kernels``: the compiled loops)
``protocols``        which run is kept: the paper's (top runs evaluated) or the code's
``ac_refine``        :func:`refine_policy`: runs, the protocol, the evaluations
``objective``        the exact optimizer's counted objective J and its fence test
``newton``           trust-region Newton steps on the barrier objective
``held_fence``       SQP steps holding the conditioning fence (the default end)
``climb``            one start's stages (:class:`Climb`): L-BFGS-B, Newton steps, the held fence
``optimize``         :func:`optimize_exact`: every start climbed, the best end point
``options``          the optimizer's command-line options
``exact_refine``     :func:`refine_exact`: the exact optimizer from several starts
``job``              :func:`refine_theta_file`: the work of ``python -m mothfit.refine``
===================  ===========================================================

``python -m mothfit.refine`` is its command line (:mod:`mothfit.cli.refine`).
"""

from .ac_refine import Refinement, refine_policy
from .actor_critic import VARIANTS, ActorCriticConfig, RunResult, run_actor_critic, run_many
from .exact_refine import ExactRefinement, refine_exact
from .job import RefineJob, RefineOutcome, RefineSource, load_source, refine_theta_file
from .optimize import ExactOptimum, OptimizeConfig, StartResult, optimize_exact
from .protocols import PROTOCOLS, Protocol, Selection, diverged_runs, select_runs

__all__ = ["ActorCriticConfig", "RunResult", "run_actor_critic", "run_many", "VARIANTS", "Protocol",
    "PROTOCOLS", "Selection", "diverged_runs", "select_runs", "Refinement", "refine_policy",
    "OptimizeConfig", "StartResult", "ExactOptimum", "optimize_exact", "ExactRefinement", "refine_exact", "RefineJob", "RefineSource", "RefineOutcome", "load_source",
    "refine_theta_file"]
