"""A policy measured: exactly on the chain of Eq. (11), damped, on the full MDP, and simulated.

=================  =============================================================
``chain``          the reduced chain over cells of Eq. (11) (compiled pass)
``stationary``     its stationary distribution: sparse LU (``pardiso``: MKL's), damped
``mdp_chain``      the full chain of the MDP over (cell, heading, previous action)
``gradient``       the exact gradient of J (adjoint; ``gradient_kernels``: its pass)
``simulation``     the full MDP by Monte Carlo (``prefetch``: its memory hint)
``agents``         several policies simulated as one sweep of chunks of agents
``evaluation``     :func:`evaluate_policy`, :func:`assess`: a policy three ways
``job``            :func:`evaluate_theta_files`: the work of ``python -m mothfit.evaluate``
=================  =============================================================

``python -m mothfit.evaluate`` is its command line (:mod:`mothfit.cli.evaluate`).
"""

from .agents import AgentChunk, simulate_chunk, simulate_policies
from .chain import chain_matrix, move_probabilities, reduced_chain
from .evaluation import Evaluation, PolicyAssessment, assess, assess_policy, damped_start, evaluate_policy
from .gradient import (
    KMS_SPAN,
    MAX_CONDITION,
    ExactGradient,
    average_reward_gradient,
    chain_and_derivative,
    derivative_along,
    log_condition_gradient,
)
from .job import EvaluateJob, EvaluateOutcome, evaluate_theta_files
from .mdp_chain import full_chain_average_reward, full_chain_nbytes
from .simulation import (
    AGENT_BLOCK,
    DEFAULT_AGENTS,
    DEFAULT_BURN_IN,
    DEFAULT_STEPS,
    EXACT_SCORE_RANGE,
    Z_95,
    Simulation,
    SimulationConfig,
    kernel_support,
    parse_budget,
    simulate,
    simulation_nbytes,
)
from .stationary import (
    DAMPING,
    LU_BACKENDS,
    N_DAMPED,
    PARDISO_MIN_CELLS,
    UNIFORM_MIX,
    StationarySolve,
    damped_iteration,
    describe_solve,
    lu_backend,
    stationary_distribution,
    stationary_solve,
    torus_dissection,
)

__all__ = ["Evaluation", "damped_start", "evaluate_policy", "PolicyAssessment", "assess", "assess_policy",
    "move_probabilities", "chain_matrix", "reduced_chain", "DAMPING", "LU_BACKENDS", "PARDISO_MIN_CELLS",
    "N_DAMPED", "UNIFORM_MIX", "StationarySolve", "stationary_solve", "stationary_distribution",
    "damped_iteration", "torus_dissection", "lu_backend", "describe_solve", "full_chain_average_reward",
    "full_chain_nbytes", "KMS_SPAN", "MAX_CONDITION", "ExactGradient", "derivative_along", "chain_and_derivative",
    "average_reward_gradient", "log_condition_gradient", "AGENT_BLOCK", "DEFAULT_AGENTS", "DEFAULT_STEPS",
    "DEFAULT_BURN_IN", "EXACT_SCORE_RANGE", "Z_95", "SimulationConfig", "Simulation", "parse_budget",
    "kernel_support", "simulate", "simulation_nbytes", "AgentChunk", "simulate_chunk", "simulate_policies", "EvaluateJob", "EvaluateOutcome", "evaluate_theta_files"]
