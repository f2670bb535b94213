"""mothfit: learn a navigation policy from hawkmoth flight data and refine it for drones.

Implements Zhu, Ataei, Liu, Munk, Daniel & Paschalidis, "Learning from animals: How to
Navigate Complex Terrains" (PLOS Comput. Biol.), with the conventions of the authors'
published analysis (see ``docs/conventions.md``).

The main functions are importable from the package itself (loaded on first use, so that
``import mothfit`` stays cheap)::

    import mothfit
    design = mothfit.load_design(data_dir)            # samples -> standardized features
    cv = mothfit.cross_validate(design.F, design.y)   # the regularization path + CV
    theta = mothfit.load_theta("out/path/theta.json")
"""

from importlib import import_module

__version__ = "0.1.0"

#: Public name -> module that defines it.
_API = {
    "load_dataset": "data",
    "Grid": "grid",
    "transition_kernel": "kernel",
    "make_samples": "samples",
    "samples_from_dataset": "samples",
    "load_design": "design",
    "FEATURES": "features",
    "DEFAULT_FEATURES": "features",
    "FEATURE_SETS": "features",
    "Standardization": "features",
    "state_space_table": "features",
    "policy": "policy",
    "ConditionalLogit": "datafit",
    "fit_lambda": "path",
    "fit_path": "path",
    "cross_validate": "cv",
    "bootstrap": "audit",
    "standard_errors": "audit",
    "solver_agreement": "audit",
    "ThetaFile": "theta",
    "load_theta": "theta",
    "save_theta": "theta",
    "RewardConfig": "reward",
    "reward_map": "reward",
    "table_nbytes": "features",
    "PolicyFeatures": "policy_features",
    "reduced_chain": "chain",
    "evaluate_policy": "evaluate",
    "refine_policy": "refine",
    "ActorCriticConfig": "actor_critic",
    "run_actor_critic": "actor_critic",
    "artificial_forest": "forests",
    "compare_in_forest": "forests",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        value = getattr(import_module(f".{_API[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'mothfit' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
